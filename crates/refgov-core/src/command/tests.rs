//! Unit tests of the command governor on tiny problems.

use super::*;

/// One variable, cost 1/2 (u - 3)^2 with r* = 1, no rows: u = 3, clamped to the limit 1.
#[test]
fn current_limit_clamps_the_plan() {
    let data = CommandData {
        h: &[1.0],
        fx: &[0.0],
        fr: &[-3.0],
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
    let ok = CommandData {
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
    assert!(CommandGovernor::new(CommandData { h: &[-1.0], ..ok }, Default::default()).is_err());
    assert!(CommandGovernor::new(CommandData { d: 0.0, ..ok }, Default::default()).is_err());
    let no_limit = CommandData { u_lim: 0.0, ..ok };
    assert!(CommandGovernor::new(no_limit, Default::default()).is_err());
    assert!(CommandGovernor::new(ok, Default::default()).is_ok());
}
