//! Unit tests of the command governor on tiny problems.

use super::*;

// The pseudo-random problem shared with the integration tests (`Lcg`, `RandomCommand`).
#[path = "../../tests/common/random_command.rs"]
mod random_command;
use random_command::{Lcg, RandomCommand};

/// One variable, cost 1/2 u^2 (no reference term), no rows, |u| <= 1.
const ONE_VARIABLE: CommandData<'static> = CommandData {
    h: &[1.0],
    fx: &[0.0],
    fr: &[0.0],
    a: &[],
    b0: &[],
    bx: &[],
    br: &[],
    mu: &[],
    step_of: &[],
    mu_late: &[],
    l: &[0.0],
    d: 1.0,
    u_lim: 1.0,
};

/// One variable, cost 1/2 (u - 3)^2 with r* = 1, no rows: u = 3, clamped to the limit 1.
#[test]
fn current_limit_clamps_the_plan() {
    let data = CommandData {
        fr: &[-3.0],
        ..ONE_VARIABLE
    };
    let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let d = g.step(&[0.0], 1.0);
    assert_eq!(d.status, CommandStatus::Converged);
    assert!((g.plan()[0] - 3.0).abs() < 1e-12);
    assert!((d.u - 1.0).abs() < 1e-12);
}

/// Two variables, a hinge row pulling z0 + z1 below 1 with a large weight.
#[test]
fn hinge_row_is_nearly_enforced() {
    let data = CommandData {
        h: &[1.0, 0.0, 0.0, 1.0],
        fx: &[0.0, 0.0],
        fr: &[-2.0, -2.0],
        a: &[1.0, 1.0],
        b0: &[1.0],
        bx: &[0.0],
        br: &[0.0],
        mu: &[1e6],
        step_of: &[],
        mu_late: &[],
        l: &[0.0],
        d: 2.0,
        u_lim: 10.0,
    };
    let mut g = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let d = g.step(&[0.0], 1.0);
    assert_eq!(d.status, CommandStatus::Converged);
    let z = g.plan();
    assert!((z[0] + z[1] - 1.0).abs() < 1e-5);
    assert!((d.r - z[0] / 2.0).abs() < 1e-12);
}

#[test]
fn budget_answer_keeps_the_current_limit() {
    let data = CommandData {
        h: &[1.0, 0.9, 0.9, 1.0],
        fx: &[5.0, 0.0, 0.0, 5.0],
        fr: &[0.0, 0.0],
        a: &[1.0, -1.0],
        b0: &[0.0],
        bx: &[0.0, 0.0],
        br: &[0.0],
        mu: &[1e8],
        step_of: &[],
        mu_late: &[],
        l: &[3.0, -1.0],
        d: 0.25,
        u_lim: 0.5,
    };
    let opts = CommandOptions {
        max_iter: 1,
        line_search: 1,
        ..Default::default()
    };
    let mut g = CommandGovernor::new(data, opts).unwrap();
    for x in [[1.0, 2.0], [-40.0, 3.0], [1e6, -1e6]] {
        let d = g.step(&x, 0.0);
        assert!(d.u.abs() <= 0.5 * (1.0 + 1e-12), "{d:?}");
    }
    let bad = g.step(&[f64::NAN, 0.0], 0.0);
    assert_eq!(bad.status, CommandStatus::InvalidInput);
    assert!(bad.r.is_finite());
}

#[test]
fn rejects_bad_data() {
    let ok = ONE_VARIABLE;
    assert!(CommandGovernor::new(CommandData { h: &[-1.0], ..ok }, Default::default()).is_err());
    assert!(CommandGovernor::new(CommandData { d: 0.0, ..ok }, Default::default()).is_err());
    let no_limit = CommandData { u_lim: 0.0, ..ok };
    assert!(CommandGovernor::new(no_limit, Default::default()).is_err());
    assert!(CommandGovernor::new(ok, Default::default()).is_ok());
}

/// The contract of `problem` / `step_with_plan`: `step(x, r)` equals `problem(x, r)` + the
/// own solve + `step_with_plan(x, r, z_own)` bit for bit, sample after sample (deadline,
/// certified and shifted plans, warm starts all carried along), but the decision's `cost`,
/// which `step` takes from the solve (agreeing to rounding: relative 1e-8), and `problem`
/// changes no state.
#[test]
fn step_is_problem_plus_own_solve_plus_step_with_plan() {
    use alloc::vec::Vec;
    let (n, nz, rows) = (3, 6, 40);
    let mut rng = Lcg(3);
    let spec = RandomCommand {
        nz,
        rows,
        fx_scale: 3.0,
        bx_scale: 1.0,
        br_scale: 0.1,
    };
    let owned = spec.draw(&mut || rng.sym(), &[0.5, -1.0, 0.25], 2.0, 3.0);
    let (data, h, a) = (owned.as_data(), &owned.h, &owned.a);
    // Certification on a stable loop: u, and one more output, 12 horizon samples.
    let am = [0.9, 0.05, 0.0, 0.0, 0.8, 0.1, 0.0, 0.0, 0.7];
    let bm = [0.1, -0.05, 0.2];
    let cz = [0.5, -1.0, 0.25, 0.3, 0.0, -0.2];
    let block_of: Vec<u32> = (0..12u32).map(|j| (j / 2).min(nz as u32 - 1)).collect();
    let th: Vec<f64> = (0..8 * n).map(|_| 0.1 * rng.sym()).collect();
    let tg: Vec<f64> = (0..8).map(|_| rng.sym()).collect();
    let check = CheckData {
        a: &am,
        b: &bm,
        cz: &cz,
        dz: &[2.0, 0.0],
        ez: &[0.0, 0.0],
        lo: &[-3.0, -2.0],
        hi: &[3.0, 2.0],
        block_of: &block_of,
        th: &th,
        tg: &tg,
        tm: &[1.0; 8],
        te: &[0.0; 8],
        tol: 1e-10,
        terminal_tol: 1e-8,
    };
    let states: Vec<[f64; 3]> = (0..200)
        .map(|k| {
            let s = [0.01, 0.3, 3.0][k % 3];
            [s * rng.sym(), s * rng.sym(), s * rng.sym()]
        })
        .collect();
    for (max_iter, with_check) in [(1, false), (3, true), (60, true)] {
        let opts = CommandOptions {
            max_iter,
            shift: 2,
            ..Default::default()
        };
        let mut own = CommandGovernor::with_check(data, with_check.then_some(check), opts).unwrap();
        let mut ext = own.clone();
        let mut shadow = own.clone();
        let mut guarantees = [0usize; 3];
        let mut worst_s = 0.0f64;
        for (k, x) in states.iter().enumerate() {
            let r_star = 0.1 * rng.sym();
            let want = own.step(x, r_star);
            guarantees[want.guarantee as usize] += 1;
            // The problem as an external solver sees it, solved here by the own solver.
            let p = ext.problem(x, r_star).unwrap();
            assert_eq!((p.nz, p.rows), (nz, rows));
            assert_eq!(p.h, &h[..]);
            assert_eq!(p.a, &a[..]);
            assert!(p.lo.iter().zip(p.hi).all(|(lo, hi)| lo <= hi));
            let warm = p.warm.to_vec();
            shadow.solver.z.copy_from_slice(&warm);
            shadow.solver.f.copy_from_slice(p.f);
            shadow.solver.b.copy_from_slice(p.b);
            shadow.solver.w.copy_from_slice(p.w);
            let (_, it, status) = shadow.solver.solve(max_iter, opts.line_search);
            let z = shadow.solver.z.clone();
            let s_solve = shadow.solver.s.clone();
            shadow.solver.z.copy_from_slice(&warm);
            // `problem` leaves the state alone: asking twice gives the same problem.
            let again = ext.problem(x, r_star).unwrap();
            assert_eq!(again.warm, &z_warm_of(&shadow)[..]);
            // With the answer's status: a budget-stopped answer's miss is the budget's.
            let got = if status == CommandStatus::Converged {
                ext.step_with_plan(x, r_star, &z, it)
            } else {
                ext.step_with_answer(x, r_star, &z, it, status)
            };
            // Every field bit for bit but the cost: `step` takes the solve's own objective
            // and excesses `s` (kept along its steps), `step_with_plan` recomputes both from
            // the answer. The cost is reported, never compared (the plan's choice and the
            // certification read `z` alone): the two agree to rounding, the largest here 1.2e-9
            // relative (60 penalty iterations, each adding its step's change; 4.9e-10 at 3,
            // 7.9e-11 at 1), bounded below by 1e-8. The deadline reads `s` against
            // `deadline_tol`: the solve's `s` is the recomputed one to 2.6e-15 relative here
            // (bounded by 1e-3 of DEADLINE_RECHECK, the margin within which `finish`
            // recomputes it), so `meets_deadline` and the deadline are the same bit for bit.
            let mut chk = shadow.solver.clone();
            chk.z.copy_from_slice(&z);
            chk.evaluate();
            for (a, b) in chk.s.iter().zip(&s_solve) {
                worst_s = worst_s.max((a - b).abs() / a.abs().max(1.0));
            }
            let same = CommandDecision {
                status: want.status,
                cost: want.cost,
                ..got
            };
            assert_eq!(
                (same.r.to_bits(), same.u.to_bits()),
                (want.r.to_bits(), want.u.to_bits()),
                "max_iter {max_iter} sample {k}"
            );
            let rel = (got.cost - want.cost).abs() / want.cost.abs().max(1.0);
            assert!(
                rel <= 1e-8,
                "max_iter {max_iter} sample {k}: cost {rel:e} relative"
            );
            assert_eq!(same, want, "max_iter {max_iter} sample {k}");
            assert_eq!(ext.plan(), own.plan());
            assert_eq!(ext.certified_plan(), own.certified_plan());
        }
        if with_check {
            assert!(guarantees[0] > 0, "{guarantees:?}");
        }
        assert!(
            worst_s <= 1e-3 * super::deadline::DEADLINE_RECHECK,
            "{worst_s:e}"
        );
    }
    // Invalid input: the same answer as step's.
    let mut a1 = CommandGovernor::new(data, CommandOptions::default()).unwrap();
    let mut a2 = a1.clone();
    assert!(a1.problem(&[f64::NAN, 0.0, 0.0], 0.0).is_err());
    assert!(a1.problem(&[0.0; 2], 0.0).is_err());
    let want = a1.step(&[f64::NAN, 0.0, 0.0], 0.0);
    let got = a2.step_with_plan(&[f64::NAN, 0.0, 0.0], 0.0, &[0.0; 6], 0);
    assert_eq!(got, want);
    let bad_z = a2.step_with_plan(&[0.0; 3], 0.0, &[f64::NAN; 6], 1);
    assert_eq!(bad_z.status, CommandStatus::InvalidInput);
    let short_z = a2.step_with_plan(&[0.0; 3], 0.0, &[0.0; 5], 1);
    assert_eq!(short_z.status, CommandStatus::InvalidInput);
}

/// The shadow's iterate (the warm start it was given).
fn z_warm_of(g: &CommandGovernor) -> alloc::vec::Vec<f64> {
    g.solver.z.clone()
}

/// The certification as its module docs state it, simulated sample by sample through `r`
/// (an independent twin of `Certifier`): `Some((r_c, u_next))` if `u` (per sample) with the
/// terminal reference `r_c` (given, or the admitted one nearest to `r_star`) is certified.
fn certify_twin(
    c: &CheckData<'_>,
    l: &[f64],
    d: f64,
    x: &[f64],
    r_star: f64,
    u: &[f64],
    r_c: Option<f64>,
) -> Option<(f64, f64)> {
    let n = l.len();
    let p = c.dz.len();
    let mut xj = x.to_vec();
    for &uj in u {
        let r = (uj - (0..n).map(|q| l[q] * xj[q]).sum::<f64>()) / d;
        for i in 0..p {
            let z = (0..n).map(|q| c.cz[i * n + q] * xj[q]).sum::<f64>()
                + c.dz[i] * r
                + c.ez[i] * r_star;
            let s = c.tol * c.lo[i].abs().max(c.hi[i].abs());
            if !(z <= c.hi[i] + s && z >= c.lo[i] - s) {
                return None;
            }
        }
        xj = (0..n)
            .map(|i| (0..n).map(|q| c.a[i * n + q] * xj[q]).sum::<f64>() + c.b[i] * r)
            .collect();
    }
    let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
    for (i, &g) in c.tg.iter().enumerate() {
        let s = c.terminal_tol * c.tm[i].abs();
        let rhs = c.tm[i] + c.te[i] * r_star - (0..n).map(|q| c.th[i * n + q] * xj[q]).sum::<f64>();
        if g > 0.0 {
            hi = hi.min((rhs + s) / g);
        } else if g < 0.0 {
            lo = lo.max((rhs + s) / g);
        } else if rhs + s < 0.0 {
            return None;
        }
    }
    if lo > hi {
        return None;
    }
    let rc = r_c.unwrap_or(r_star.max(lo).min(hi));
    if !(rc >= lo && rc <= hi) {
        return None;
    }
    Some((rc, (0..n).map(|q| l[q] * xj[q]).sum::<f64>() + d * rc))
}

/// The classified, simulation-free certification (`check_plan`, then `check_shifted` on the
/// shifted plan at the next state, predicted or moved off it) decides exactly as the twin
/// that simulates everything, on a loop with a last-output state (a rate row), a box row
/// (u), a state row (stroke-like) and with the box row alone (no simulation at all).
#[test]
fn classified_check_decides_as_the_full_simulation() {
    use super::certify::Certifier;
    use alloc::vec::Vec;
    let n = 4;
    let l = [0.5, -1.0, 0.25, 0.0];
    let d = 2.0;
    // States 0..3 a stable loop, state 3 the last controller output (A[3] = L, B[3] = D).
    let am = [
        0.9, 0.05, 0.0, 0.0, 0.0, 0.8, 0.1, 0.0, 0.1, 0.0, 0.7, 0.0, 0.5, -1.0, 0.25, 0.0,
    ];
    let bm = [0.1, -0.05, 0.2, 2.0];
    let cz_all = [
        0.5, -1.0, 0.25, 0.0, // u
        0.5, -1.0, 0.25, -1.0, // du
        1.0, 0.5, 0.0, 0.0, // a state output
    ];
    let mut rng = Lcg(11);
    let nz = 7;
    let block_of: Vec<u32> = (0..14u32).map(|j| (j / 2).min(nz as u32 - 1)).collect();
    // 10 random rows, then the mirrors (h, g, e negated, another m) of rows 0..6 (row 3 with
    // g = 0, row 5 with e = 0): the check pairs a row with its mirror, and takes the rest,
    // rows 7..9, alone (terminal_pairs).
    let nt = 10;
    let mirrored = 7;
    let mut th: Vec<f64> = (0..nt * n).map(|_| 0.2 * rng.sym()).collect();
    let mut tg: Vec<f64> = (0..nt).map(|_| rng.sym()).collect();
    tg[3] = 0.0;
    let mut tm = alloc::vec![1.0; nt];
    let mut te: Vec<f64> = (0..nt).map(|_| 0.1 * rng.sym()).collect();
    te[5] = 0.0;
    for i in 0..mirrored {
        let row: Vec<f64> = th[i * n..(i + 1) * n].iter().map(|v| -v).collect();
        th.extend(row);
        tg.push(-tg[i]);
        tm.push(0.7);
        te.push(-te[i]);
    }
    let nt = nt + mirrored;
    for outputs in [3usize, 1, 2] {
        let mut counts = [0usize; 4];
        let check = CheckData {
            a: &am,
            b: &bm,
            cz: &cz_all[..outputs * n],
            dz: &[d, d, 0.0][..outputs],
            ez: &[0.0, 0.0, -1.0][..outputs],
            lo: &[-1.6, -1.0, -2.0][..outputs],
            hi: &[1.6, 1.0, 2.0][..outputs],
            block_of: &block_of,
            th: &th,
            tg: &tg,
            tm: &tm,
            te: &te,
            tol: 1e-10,
            terminal_tol: 1e-8,
        };
        let mut cert = Certifier::new(&check, n, nz, &l, d).unwrap();
        assert_eq!(cert.state_outputs(), usize::from(outputs == 3));
        assert_eq!(cert.terminal_pairs(), (mirrored, nt - 2 * mirrored));
        for trial in 0..6000 {
            let s = [0.3, 1.0, 3.0][trial % 3];
            let x: Vec<f64> = (0..n).map(|_| s * rng.sym()).collect();
            let r_star = 0.1 * rng.sym();
            // A random walk, so that the rate rows hold in many plans.
            let mut z: Vec<f64> = alloc::vec![1.5 * rng.sym()];
            for _ in 1..nz {
                let v = z[z.len() - 1] + 0.7 * rng.sym();
                z.push(v);
            }
            let u: Vec<f64> = block_of.iter().map(|&k| z[k as usize]).collect();
            let want = certify_twin(&check, &l, d, &x, r_star, &u, None);
            let got = cert.check_plan(&x, r_star, &z);
            assert_eq!(
                got.is_some(),
                want.is_some(),
                "trial {trial}: {got:?} {want:?}"
            );
            let (Some(got), Some((rc, u_next))) = (got, want) else {
                counts[0] += 1;
                continue;
            };
            counts[1] += 1;
            assert!((got.r_c - rc).abs() <= 1e-12 && (got.u_next - u_next).abs() <= 1e-9);
            // The shifted plan at the model's next state, moved off it in two of three trials.
            cert.advance(&x, z[0], got.r_c);
            let mut plan: Vec<f64> = u[1..].to_vec();
            plan.push(got.u_next);
            let r0 = (z[0] - (0..n).map(|q| l[q] * x[q]).sum::<f64>()) / d;
            let off = [0.0, 1.0, 20.0][(trial / 3) % 3];
            let x1: Vec<f64> = (0..n)
                .map(|i| {
                    (0..n).map(|q| am[i * n + q] * x[q]).sum::<f64>() + bm[i] * r0 + off * rng.sym()
                })
                .collect();
            let r1 = 0.1 * rng.sym();
            let want = certify_twin(&check, &l, d, &x1, r1, &plan, Some(got.r_c));
            let held = cert.check_shifted(&x1, r1, &plan, got.r_c);
            assert_eq!(
                held.is_some(),
                want.is_some(),
                "trial {trial}: {held:?} {want:?}"
            );
            counts[2 + usize::from(held.is_some())] += 1;
            if let (Some(h), Some((_, u_next))) = (held, want) {
                assert!((h.u_next - u_next).abs() <= 1e-9);
            }
        }
        // Both answers of both checks occur often enough to mean something.
        assert!(
            counts.iter().all(|&c| c > 20),
            "{outputs} outputs: {counts:?}"
        );
    }
}

/// Three variables, cost 1/2 |z - (3, -3, 0.5)|^2 plus a coupling, simple-bound rows
/// `|z_j| <= 1` (one coefficient, constant right-hand side), one state-dependent row and one
/// general row: the bounds solver keeps the bounds exactly and finds the penalty solver's
/// plan (the penalty's overshoot of O(multiplier / weight) aside).
#[test]
fn bounds_solver_keeps_the_bounds_exactly() {
    let h = [2.0, 0.5, 0.0, 0.5, 2.0, 0.3, 0.0, 0.3, 1.0];
    #[rustfmt::skip]
    let a = [
        1.0, 0.0, 0.0,
        -1.0, 0.0, 0.0,
        0.0, 2.0, 0.0,
        0.0, -2.0, 0.0,
        0.0, 0.0, 1.0, // rhs depends on x: stays a penalty row
        1.0, 1.0, 1.0, // general row
    ];
    let bx = [0.0, 0.0, 0.0, 0.0, 1.0, 0.0];
    let data = CommandData {
        h: &h,
        fx: &[0.0; 3],
        fr: &[-6.0, 6.0, -0.5],
        a: &a,
        b0: &[1.0, 1.0, 2.0, 2.0, 0.2, 0.5],
        bx: &bx,
        br: &[0.0; 6],
        mu: &[1e9; 6],
        step_of: &[],
        mu_late: &[],
        l: &[0.0],
        d: 1.0,
        u_lim: 10.0,
    };
    let mut plans = alloc::vec::Vec::new();
    for solver in [CommandSolver::Penalty, CommandSolver::Bounds] {
        let opts = CommandOptions {
            solver,
            ..Default::default()
        };
        let mut g = CommandGovernor::new(data, opts).unwrap();
        let d = g.step(&[0.1], 1.0);
        assert_eq!(d.status, CommandStatus::Converged, "{solver:?}");
        plans.push(g.plan().to_vec());
    }
    let (p, b) = (&plans[0], &plans[1]);
    // Bounds: z0 <= 1 and z1 >= -1 exactly.
    assert!(b[0] <= 1.0 && b[1] >= -1.0, "{b:?}");
    assert_eq!(b[0], 1.0);
    assert_eq!(b[1], -1.0);
    for (x, y) in p.iter().zip(b) {
        assert!((x - y).abs() < 1e-6, "{p:?} vs {b:?}");
    }
    // The problem the bounds solver sees states the bounds and drops those rows' weights.
    let opts = CommandOptions {
        solver: CommandSolver::Bounds,
        ..Default::default()
    };
    let mut g = CommandGovernor::new(data, opts).unwrap();
    let pr = g.problem(&[0.1], 1.0).unwrap();
    assert_eq!(pr.lo, &[-1.0, -1.0, f64::NEG_INFINITY]);
    assert_eq!(pr.hi, &[1.0, 1.0, f64::INFINITY]);
    assert_eq!(pr.w, &[0.0, 0.0, 0.0, 0.0, 1e9, 1e9]);
}

/// The uncertified fallback's braking (docs/beyond.md, "After the disturbance") on a rigid
/// stage with unit mass and sample time (`y+ = y + v + u/2`, `v+ = v + u`), |u| <= 1 and a
/// stroke |y| <= `S`, under a PD loop `u = -y - v + r` (so `u = L x + D r`, `L = [-1, -1]`,
/// `D = 1`), and a terminal set that admits nothing (no plan ever certifies: every step is
/// the fallback). The solver's answer is adversarial, every output +1 (towards the stroke):
/// from states braking can stop, the governor keeps |y| <= S at every sample, applies the
/// answer while braking from where it leads still stops in time, and brakes otherwise; from a
/// state past the stroke it reports `None`.
#[test]
fn braking_fallback_keeps_the_stroke_against_an_adversarial_answer() {
    let s = 10.0;
    let (l, d) = ([-1.0, -1.0], 1.0);
    // Closed loop A = Ap + bp L, B = bp D.
    let am = [1.0 - 0.5, 1.0 - 0.5, -1.0, 1.0 - 1.0];
    let bm = [0.5, 1.0];
    let h = [
        1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
    ];
    let data = CommandData {
        h: &h,
        fx: &[0.0; 8],
        fr: &[0.0; 4],
        a: &[],
        b0: &[],
        bx: &[],
        br: &[],
        mu: &[],
        step_of: &[],
        mu_late: &[],
        l: &l,
        d,
        u_lim: 1.0,
    };
    let check = CheckData {
        a: &am,
        b: &bm,
        cz: &[-1.0, -1.0, 1.0, 0.0],
        dz: &[1.0, 0.0],
        ez: &[0.0, -1.0],
        lo: &[-1.0, -s],
        hi: &[1.0, s],
        block_of: &[0, 1, 2, 3],
        // One row 0 <= -1: no terminal state is admitted.
        th: &[0.0, 0.0],
        tg: &[0.0],
        tm: &[-1.0],
        te: &[0.0],
        tol: 1e-12,
        terminal_tol: 1e-9,
    };
    let step = |x: [f64; 2], u: f64| [x[0] + x[1] + 0.5 * u, x[1] + u];
    let mut g = CommandGovernor::with_check(data, Some(check), CommandOptions::default()).unwrap();
    let push = [1.0; 4];
    // From rest far from the stroke the answer is applied; then the stage is braked in time.
    let mut x = [0.0, 0.0];
    let (mut pushed, mut braked) = (0, 0);
    for k in 0..200 {
        let dec = g.step_with_plan(&x, 0.0, &push, 1);
        assert_eq!(dec.guarantee, CommandGuarantee::CurrentSample, "sample {k}");
        assert!(dec.u.abs() <= 1.0, "sample {k}: u = {}", dec.u);
        if (dec.u - 1.0).abs() < 1e-12 {
            pushed += 1;
        } else {
            braked += 1;
        }
        x = step(x, dec.u);
        assert!(x[0] <= s * (1.0 + 1e-9), "sample {k}: y = {}", x[0]);
    }
    assert!(pushed > 0 && braked > 0, "{pushed} {braked}");
    // It ends close to the stroke: the answer is applied whenever braking still stops.
    assert!(x[0] > 0.8 * s, "y = {}", x[0]);
    // Moving fast at the stroke (no braking can stop it in time): past the stroke it says
    // None, and it brakes (the least excursion) while moving further out.
    let mut x = [s - 1.0, 3.0];
    let mut none = 0;
    for _ in 0..10 {
        let dec = g.step_with_plan(&x, 0.0, &push, 1);
        if x[0] > s * (1.0 + 1e-9) {
            assert_eq!(dec.guarantee, CommandGuarantee::None);
            none += 1;
        }
        if x[1] > 0.0 {
            assert!(
                dec.u < 0.0,
                "braking while moving out: u = {} x = {x:?}",
                dec.u
            );
        }
        x = step(x, dec.u);
    }
    assert!(none > 0);
    // At rest past the stroke (the speed a rounding from 0, of either sign): an answer that
    // moves the stage back in is applied, one that moves it further out is braked (held).
    for v in [0.0, 1e-15, -1e-15] {
        let x = [s + 1.0, v];
        let back = g.step_with_plan(&x, 0.0, &[-1.0; 4], 1);
        assert_eq!(back.guarantee, CommandGuarantee::None);
        assert!(
            (back.u + 1.0).abs() < 1e-12,
            "v = {v}: back in, u = {}",
            back.u
        );
        let out = g.step_with_plan(&x, 0.0, &push, 1);
        assert!(out.u.abs() < 1e-9, "v = {v}: held, u = {}", out.u);
    }
}
