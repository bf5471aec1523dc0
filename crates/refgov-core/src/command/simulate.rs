//! `simulate_command`: whole closed-loop runs of plant + controller + command governor.

use super::data::check_len;
use super::CommandGovernor;
use crate::error::Error;
use crate::sim::{check_loop, run_loop, Controller, Plant, SimOptions};

/// Output buffers of [`simulate_command`], one entry per sample.
pub struct CommandTrace<'a> {
    /// Applied reference [m].
    pub r: &'a mut [f64],
    /// Controller output (applied plant input; no saturation in the loop) [N].
    pub u: &'a mut [f64],
    /// Measured output y [m].
    pub y: &'a mut [f64],
    /// Plan's terminal reference [m].
    pub r_c: &'a mut [f64],
    /// Newton iterations used.
    pub iterations: &'a mut [u32],
    /// [`CommandStatus`] code.
    pub status: &'a mut [u8],
    /// The plan's settling deadline (predicted samples).
    pub deadline: &'a mut [u32],
    /// [`super::CommandGuarantee`] code.
    pub guarantee: &'a mut [u8],
    /// Closed-loop state `[x_p, x_c]` at the start of each sample (N x n, row-major).
    pub x: &'a mut [f64],
}

/// Runs `w.len()` samples of plant + controller + command governor (no clipping: the
/// governor keeps the controller output in its limit). The loop is the one of
/// [`crate::sim::simulate`]: measure y, choose r, `u = C_c x_c + D_c (r - y)`, advance.
#[allow(clippy::too_many_arguments)]
pub fn simulate_command(
    plant: &Plant,
    ctrl: &Controller,
    w: &[f64],
    r_star: &[f64],
    gov: &mut CommandGovernor,
    xp0: &[f64],
    xc0: &[f64],
    out: CommandTrace<'_>,
) -> Result<(), Error> {
    let (np, nc) = check_loop(plant, ctrl, w, r_star, &SimOptions::default(), xp0, xc0)?;
    let n = np + nc;
    let steps = w.len();
    if gov.n() != n {
        return Err(Error::Shape("governor (states)", n, gov.n()));
    }
    for (len, name) in [
        (out.r.len(), "trace r"),
        (out.u.len(), "trace u"),
        (out.y.len(), "trace y"),
        (out.r_c.len(), "trace r_c"),
        (out.iterations.len(), "trace iterations"),
        (out.status.len(), "trace status"),
        (out.deadline.len(), "trace deadline"),
        (out.guarantee.len(), "trace guarantee"),
    ] {
        if len != steps {
            return Err(Error::Shape(name, steps, len));
        }
    }
    check_len("trace x", out.x, steps * n)?;
    let CommandTrace {
        r: r_out,
        u: u_out,
        y: y_out,
        r_c: r_c_out,
        iterations: iterations_out,
        status: status_out,
        deadline: deadline_out,
        guarantee: guarantee_out,
        x: x_out,
    } = out;
    // No saturation in the loop: the plant input is the controller output itself.
    let choose = |k: usize, x: &[f64]| {
        let dec = gov.step(x, r_star[k]);
        r_out[k] = dec.r;
        r_c_out[k] = dec.r_c;
        iterations_out[k] = dec.iterations;
        status_out[k] = dec.status as u8;
        deadline_out[k] = dec.deadline;
        guarantee_out[k] = dec.guarantee as u8;
        dec.r
    };
    let record = |k: usize, y: f64, _u_cmd: f64, u: f64| {
        y_out[k] = y;
        u_out[k] = u;
    };
    run_loop(
        plant,
        ctrl,
        w,
        &SimOptions::default(),
        xp0,
        xc0,
        x_out,
        choose,
        record,
    );
    Ok(())
}

/// Runs the governor from many initial states, no disturbance: for each row of `x0`
/// (`runs x n`, row-major, split `[x_p, x_c]` at the plant size) a reset governor takes its
/// first step with `first_iter` Newton iterations and every later one with its own budget, for
/// `steps` samples. Writes the applied references (`runs x steps`), the guarantee codes
/// (`runs x steps`) and the states before each sample (`runs x steps x n`). The recursive
/// feasibility test drives this: from a state with a certified first plan, a one-iteration
/// budget must keep every limit for ever.
#[allow(clippy::too_many_arguments)]
pub fn simulate_command_batch(
    plant: &Plant,
    ctrl: &Controller,
    gov: &mut CommandGovernor,
    x0: &[f64],
    steps: usize,
    first_iter: u32,
    r_out: &mut [f64],
    guarantee_out: &mut [u8],
    x_out: &mut [f64],
) -> Result<(), Error> {
    let n = gov.n();
    let np = plant.a.nrows();
    let w = alloc::vec![0.0; steps];
    let r_star = alloc::vec![0.0; steps];
    let (xp0, xc0) = x0.get(..n).unwrap_or(&[]).split_at(np.min(n));
    check_loop(plant, ctrl, &w, &r_star, &SimOptions::default(), xp0, xc0)?;
    if np + ctrl.a.nrows() != n {
        return Err(Error::Shape("governor (states)", np + ctrl.a.nrows(), n));
    }
    if n == 0 || x0.len() % n != 0 {
        return Err(Error::Shape("x0 (runs x n)", n, x0.len()));
    }
    let runs = x0.len() / n;
    check_len("r_out", r_out, runs * steps)?;
    check_len("x_out", x_out, runs * steps * n)?;
    if guarantee_out.len() != runs * steps {
        return Err(Error::Shape(
            "guarantee_out",
            runs * steps,
            guarantee_out.len(),
        ));
    }
    let budget = gov.options().max_iter;
    let r0 = gov.options().r0;
    for k in 0..runs {
        gov.reset(r0)?;
        let (xp0, xc0) = x0[k * n..(k + 1) * n].split_at(np);
        let rs = &mut r_out[k * steps..(k + 1) * steps];
        let gs = &mut guarantee_out[k * steps..(k + 1) * steps];
        let choose = |j: usize, x: &[f64]| {
            gov.set_max_iter(if j == 0 { first_iter } else { budget });
            let dec = gov.step(x, 0.0);
            rs[j] = dec.r;
            gs[j] = dec.guarantee as u8;
            dec.r
        };
        run_loop(
            plant,
            ctrl,
            &w,
            &SimOptions::default(),
            xp0,
            xc0,
            &mut x_out[k * steps * n..(k + 1) * steps * n],
            choose,
            |_, _, _, _| {},
        );
    }
    gov.set_max_iter(budget);
    Ok(())
}
