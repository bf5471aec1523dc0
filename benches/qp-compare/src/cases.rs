//! The exported cases (`data/cases.json`, `benches/python/export_qp_compare.py`): each one
//! the command governor `refgov reproduce` runs (matrices and certification data), its closed
//! loop and disturbance, the bound, and Python's own settling to check the replay against.

use refgov_core::command::{
    CheckDataOwned, CommandDataOwned, CommandGovernor, CommandOptions, CommandSolver,
    NO_WORK_BUDGET,
};
use serde_json::Value;

/// The cases file next to the package.
pub const CASES_JSON: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/cases.json");

/// The closed loop `x+ = a x + b r + bw w`, `y = c x`, `u = l x + d r`.
#[derive(Debug, Clone)]
pub struct Loop {
    /// States.
    pub n: usize,
    /// Plant states (the first ones).
    pub np: usize,
    /// n x n, row-major.
    pub a: Vec<f64>,
    /// n.
    pub b: Vec<f64>,
    /// n.
    pub bw: Vec<f64>,
    /// n.
    pub c: Vec<f64>,
    /// n.
    pub l: Vec<f64>,
    /// Feedthrough.
    pub d: f64,
}

impl Loop {
    /// One sample: `x <- a x + b r + bw w`.
    pub fn advance(&self, x: &mut [f64], r: f64, w: f64, tmp: &mut [f64]) {
        let n = self.n;
        for (i, t) in tmp[..n].iter_mut().enumerate() {
            let row = &self.a[i * n..(i + 1) * n];
            *t = row.iter().zip(x.iter()).map(|(p, q)| p * q).sum::<f64>()
                + self.b[i] * r
                + self.bw[i] * w;
        }
        x.copy_from_slice(&tmp[..n]);
    }

    /// `y = c x`.
    pub fn y(&self, x: &[f64]) -> f64 {
        self.c.iter().zip(x).map(|(p, q)| p * q).sum()
    }

    /// `u = l x + d r`.
    pub fn u(&self, x: &[f64], r: f64) -> f64 {
        self.l.iter().zip(x).map(|(p, q)| p * q).sum::<f64>() + self.d * r
    }
}

/// One case.
#[derive(Debug, Clone)]
pub struct Case {
    /// "paper", "rate", "paper_rt", "rate_rt", "paper_rt_10khz".
    pub name: String,
    /// The limits, as `refgov` describes them.
    pub limits: String,
    /// The governor's matrices (row-major) and scalars.
    pub data: CommandDataOwned,
    /// Warm-start shift.
    pub shift: usize,
    /// The design's deadline-search tolerance [um] (`deadline_tol`; the core's default in
    /// files exported before the design carried it).
    pub deadline_tol: f64,
    /// The per-sample algorithm the design is made for (`solver` in the design; the penalty
    /// solver in files exported before the design carried it).
    pub solver: CommandSolver,
    /// Certification data (None: the design has none).
    pub check: Option<CheckDataOwned>,
    /// The real-time budget at the case's sample period (`refgov.command.rt_max_iter(ts)`).
    pub rt_max_iter: u32,
    /// The real-time setting's work budget per step (`refgov.command.rt_work_budget(design)`)
    /// [instructions], which the governor at `rt_max_iter` runs with; none in files exported
    /// before it was carried.
    pub rt_work_budget: u32,
    /// The loop.
    pub lp: Loop,
    /// Disturbance per sample [N].
    pub w: Vec<f64>,
    /// Original reference [m].
    pub r_star: f64,
    /// Settling band [m].
    pub tol: f64,
    /// Sample time [s].
    pub ts: f64,
    /// The time-optimal bound with the case's limits [s].
    pub time_optimal_s: Option<f64>,
    /// Python's settling (refgov reproduce) for `command` and `command_rt` [s].
    pub python_settling: [Option<f64>; 2],
    /// Python's applied references for `command` and `command_rt` [m].
    pub python_r: [Vec<f64>; 2],
}

fn num(v: &Value) -> Result<f64, String> {
    match v {
        Value::Number(n) => n.as_f64().ok_or_else(|| "bad number".into()),
        Value::String(s) if s == "inf" => Ok(f64::INFINITY),
        Value::String(s) if s == "-inf" => Ok(f64::NEG_INFINITY),
        other => Err(format!("not a number: {other}")),
    }
}

/// A number, or the flattened (row-major) numbers of nested arrays.
fn flat(v: &Value, out: &mut Vec<f64>) -> Result<(), String> {
    match v {
        Value::Array(items) => items.iter().try_for_each(|x| flat(x, out)),
        other => {
            out.push(num(other)?);
            Ok(())
        }
    }
}

fn get<'a>(v: &'a Value, k: &str) -> Result<&'a Value, String> {
    v.get(k).ok_or_else(|| format!("missing key {k:?}"))
}

fn vec_of(v: &Value, k: &str) -> Result<Vec<f64>, String> {
    let mut out = Vec::new();
    let x = get(v, k)?;
    if !x.is_null() {
        flat(x, &mut out).map_err(|e| format!("{k}: {e}"))?;
    }
    Ok(out)
}

fn opt_num(v: &Value) -> Option<f64> {
    num(v).ok()
}

impl Case {
    fn parse(c: &Value) -> Result<Self, String> {
        let d = get(c, "design")?;
        let data = CommandDataOwned {
            h: vec_of(d, "h")?,
            fx: vec_of(d, "fx")?,
            fr: vec_of(d, "fr")?,
            a: vec_of(d, "a")?,
            b0: vec_of(d, "b0")?,
            bx: vec_of(d, "bx")?,
            br: vec_of(d, "br")?,
            mu: vec_of(d, "mu")?,
            step_of: vec_of(d, "step_of")?.iter().map(|&v| v as i64).collect(),
            mu_late: vec_of(d, "mu_late")?,
            u_lim: num(get(d, "u_lim")?)?,
            l: vec_of(d, "l_row")?,
            d: num(get(d, "d")?)?,
        };
        let check = match d.get("check") {
            None | Some(Value::Null) => None,
            Some(ch) => {
                let mut check = CheckDataOwned {
                    block_of: vec_of(ch, "block_of")?.iter().map(|&b| b as u32).collect(),
                    tol: num(get(ch, "tol")?)?,
                    terminal_tol: num(get(ch, "terminal_tol")?)?,
                    ..Default::default()
                };
                for (slot, k) in check.reals_mut().into_iter().zip(CheckDataOwned::REALS) {
                    *slot = vec_of(ch, k).map_err(|e| format!("check: {e}"))?;
                }
                Some(check)
            }
        };
        let lp = get(c, "loop")?;
        let la = vec_of(lp, "a")?;
        let n = vec_of(lp, "b")?.len();
        let py = get(c, "python")?;
        Ok(Self {
            name: get(c, "name")?.as_str().unwrap_or("?").into(),
            limits: get(c, "limits")?.as_str().unwrap_or("").into(),
            data,
            shift: num(get(d, "shift")?)? as usize,
            deadline_tol: match d.get("deadline_tol") {
                None | Some(Value::Null) => CommandOptions::default().deadline_tol,
                Some(v) => num(v).map_err(|e| format!("deadline_tol: {e}"))?,
            },
            solver: match d.get("solver") {
                None | Some(Value::Null) => CommandSolver::Penalty,
                Some(Value::String(s)) if s == "penalty" => CommandSolver::Penalty,
                Some(Value::String(s)) if s == "bounds" => CommandSolver::Bounds,
                Some(other) => return Err(format!("solver: unknown {other}")),
            },
            check,
            rt_max_iter: num(get(c, "rt_max_iter")?)? as u32,
            rt_work_budget: match c.get("rt_work_budget") {
                None | Some(Value::Null) => NO_WORK_BUDGET,
                Some(v) => num(v)?.min(f64::from(u32::MAX)) as u32,
            },
            lp: Loop {
                n,
                np: num(get(lp, "np")?)? as usize,
                a: la,
                b: vec_of(lp, "b")?,
                bw: vec_of(lp, "bw")?,
                c: vec_of(lp, "c")?,
                l: vec_of(lp, "l")?,
                d: num(get(lp, "d")?)?,
            },
            w: vec_of(c, "w")?,
            r_star: num(get(c, "r_star")?)?,
            tol: num(get(c, "tol")?)?,
            ts: num(get(c, "ts")?)?,
            time_optimal_s: opt_num(get(c, "time_optimal_s")?),
            python_settling: [
                opt_num(get(py, "command")?),
                opt_num(get(py, "command_rt")?),
            ],
            python_r: match py.get("r") {
                Some(r) => [vec_of(r, "command")?, vec_of(r, "command_rt")?],
                None => Default::default(),
            },
        })
    }

    /// Python's applied references of `"command"` or `"command_rt"`, if exported.
    pub fn python_r(&self, method: &str) -> Option<&[f64]> {
        let r = match method {
            "command" => &self.python_r[0],
            "command_rt" => &self.python_r[1],
            _ => return None,
        };
        (!r.is_empty()).then_some(&r[..])
    }

    /// Per design row (the rows of `CommandGovernor::problem`, in order), the largest weight
    /// the row can get: `mu`, or `mu_late` for a deadline row when larger.
    pub fn max_weights(&self) -> Vec<f64> {
        let d = &self.data;
        (0..d.mu.len())
            .map(|i| {
                let late = match (d.step_of.get(i), d.mu_late.get(i)) {
                    (Some(&j), Some(&m)) if j >= 0 => m,
                    _ => 0.0,
                };
                d.mu[i].max(late)
            })
            .collect()
    }

    /// The governor `refgov.command.core_governor(design, max_iter)` builds (the design's
    /// solver); at `rt_max_iter` with the real-time setting's work budget too (`own_rt` is
    /// the real-time setting exactly).
    pub fn governor(&self, max_iter: u32) -> CommandGovernor {
        let check = self.check.as_ref().map(CheckDataOwned::as_data);
        let options = CommandOptions {
            max_iter,
            shift: self.shift,
            deadline_tol: self.deadline_tol,
            solver: self.solver,
            work_budget: if max_iter == self.rt_max_iter {
                self.rt_work_budget
            } else {
                NO_WORK_BUDGET
            },
            ..Default::default()
        };
        CommandGovernor::with_check(self.data.as_data(), check, options)
            .expect("exported design is valid")
    }
}

/// Reads every case of `path`.
pub fn load(path: &str) -> Result<Vec<Case>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("{path}: {e} (run benches/python/export_qp_compare.py)"))?;
    let doc: Value = serde_json::from_str(&text).map_err(|e| format!("{path}: {e}"))?;
    let Some(Value::Array(cases)) = doc.get("cases") else {
        return Err(format!("{path}: no cases"));
    };
    cases
        .iter()
        .map(|c| Case::parse(c).map_err(|e| format!("{path}: {e}")))
        .collect()
}
