//! The design bundle: round trips, bit-identical decisions, and every kind of corruption
//! giving a named error (never a governor).
mod common;

use refgov_core::bundle::{
    self, check, load, parse, seal, tag, write_command, write_command_certified, write_scalar,
    write_scalar_with, AnyGovernor, BundleError, CommandDesign, Kind, LoopBlocks, Precision,
    ScalarDesign, HEADER_LEN,
};
use refgov_core::command::{
    CheckDataOwned, CommandData, CommandGovernor, CommandGuarantee, CommandOptions, CommandSolver,
};
use refgov_core::{Governor, Options};

use common::{all_options, governor, system, Cmd, Flat, Rng, System};

const PROV: &[(&str, &str)] = &[("refgov_version", "0.1.0"), ("mass", "14"), ("units", "SI")];

fn scalar_bytes(f: &Flat, options: &Options, precision: Precision) -> Vec<u8> {
    write_scalar(&f.design(options, PROV), precision).unwrap()
}

fn paper_like() -> (System, Vec<u8>) {
    let sys = system(4, 12, 3);
    let bytes = scalar_bytes(&Flat::of(&sys), &Options::default(), Precision::F64);
    (sys, bytes)
}

/// The small command design of these tests.
fn cmd() -> Cmd {
    Cmd::random(11, 5)
}

fn cmd_options() -> CommandOptions {
    CommandOptions {
        max_iter: 20,
        shift: 3,
        r0: 1e-4,
        ..Default::default()
    }
}

fn command_bytes(c: &Cmd) -> Vec<u8> {
    write_command(&c.design(cmd_options(), PROV), Precision::F64).unwrap()
}

/// Certification data for [`cmd`]: its loop, three constrained outputs (u itself first, as
/// the design puts it), a 12-sample horizon and terminal rows; the limits are set so that
/// some states of [`states`] get a certified plan and others do not.
fn chk(c: &Cmd) -> CheckDataOwned {
    let (n, p, nt) = (4, 3, 6);
    let mut rng = Rng(5);
    let mut cz: Vec<f64> = (0..p * n).map(|_| 0.01 * rng.sym()).collect();
    cz[..n].copy_from_slice(&c.data.l);
    CheckDataOwned {
        a: c.a_loop.clone(),
        b: (0..n).map(|_| 0.1 * rng.sym()).collect(),
        cz,
        dz: vec![2.5, 0.0, 0.1],
        ez: vec![0.0, -1.0, 0.0],
        lo: vec![-6.0, -1.0, -2.0],
        hi: vec![6.0, 1.0, 2.5],
        block_of: (0..12u32).map(|j| (j / 2).min(7)).collect(),
        th: (0..nt * n).map(|_| 0.01 * rng.sym()).collect(),
        tg: (0..nt)
            .map(|k| if k % 2 == 0 { 1.0 } else { -1.0 })
            .collect(),
        tm: vec![50.0; nt],
        te: vec![0.0; nt],
        tol: 1e-10,
        terminal_tol: 1e-8,
    }
}

fn certified_bytes(c: &Cmd, k: &CheckDataOwned) -> Vec<u8> {
    write_command_certified(
        &c.design(cmd_options(), PROV),
        Some(&k.as_data()),
        None,
        Precision::F64,
    )
    .unwrap()
}

/// `bytes` without section `t` (count and length fixed, ID and CRC recomputed).
fn without(bytes: &[u8], t: u16) -> Vec<u8> {
    let view = parse(bytes).unwrap();
    let (_, ty, count) = view.section_list().find(|s| s.0 == t).unwrap();
    let elem = match ty {
        1 => view.precision().size(),
        2 => 4,
        3 => 8,
        _ => 1,
    };
    let start = section_at(bytes, t) - 8;
    let end = start + 8 + (count * elem).div_ceil(8) * 8;
    let mut out = [&bytes[..start], &bytes[end..]].concat();
    let sections = view.sections() as u32 - 1;
    out[32..36].copy_from_slice(&sections.to_le_bytes());
    let len = out.len() as u32;
    out[12..16].copy_from_slice(&len.to_le_bytes());
    seal(&mut out).unwrap();
    out
}

/// `bytes` without each of `sections` in turn, each to be refused as missing that section.
fn without_each(bytes: &[u8], sections: &[(u16, &'static str)]) -> Vec<Case> {
    sections
        .iter()
        .map(|&(t, name)| {
            let want = Is(BundleError::Missing(name));
            case(format!("without {name}"), without(bytes, t), want)
        })
        .collect()
}

fn states(n: usize, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = Rng(seed);
    let mut out: Vec<Vec<f64>> = (0..count)
        .map(|k| {
            let scale = [1e-4, 0.1, 10.0][k % 3];
            (0..n).map(|_| scale * rng.sym()).collect()
        })
        .collect();
    out.push(vec![f64::NAN; n]);
    out.push(vec![0.0; n + 1]);
    out
}

fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

#[test]
fn scalar_round_trip_reads_back_every_field() {
    let (sys, bytes) = paper_like();
    let view = parse(&bytes).unwrap();
    assert_eq!(view.kind(), Kind::Scalar);
    assert_eq!(view.precision(), Precision::F64);
    assert_eq!((view.n(), view.rows(), view.horizon()), (4, 26, 3));
    assert_eq!(view.len(), bytes.len());
    assert_eq!(view.u_lim(), 1.0);
    assert_eq!(view.ts(), 1e-3);
    assert_eq!(view.provenance_value("mass"), Some("14"));
    assert_eq!(view.provenance().count(), 3);
    let f = Flat::of(&sys);
    for (t, want) in [(tag::A, &f.a), (tag::H, &f.h), (tag::M, &f.m)] {
        let got: Vec<f64> = view.reals(t).unwrap().iter().collect();
        assert_eq!(&got, want);
    }
    assert_eq!(
        bundle::scalar_options(&view),
        Options::default(),
        "options survive the trip"
    );
    let listed: Vec<u16> = view.section_list().map(|(t, _, _)| t).collect();
    assert_eq!(listed.len(), view.sections());
    assert!(listed.contains(&tag::PROVENANCE));
    // The ID is 32 lowercase hex digits and a NUL.
    let hex = view.design_id().hex();
    assert_eq!(hex[32], 0);
    assert!(hex[..32]
        .iter()
        .all(|c| c.is_ascii_digit() || (b'a'..=b'f').contains(c)));
    assert_eq!(view.design_id().to_string().len(), 32);
}

#[test]
fn loaded_scalar_governor_decides_bit_for_bit_like_a_direct_one() {
    let sys = system(4, 12, 3);
    let f = Flat::of(&sys);
    for options in all_options() {
        let bytes = scalar_bytes(&f, &options, Precision::F64);
        let loaded = load(&bytes).unwrap();
        assert_eq!(loaded.id, parse(&bytes).unwrap().design_id());
        let mut from_bundle = loaded.governor;
        assert_eq!(from_bundle.kind(), Kind::Scalar);
        assert_eq!(from_bundle.precision(), Precision::F64);
        assert_eq!(from_bundle.n(), 4);
        // Every option survives the round trip, the classic governor's target included.
        assert_eq!(&bundle::scalar_options(&parse(&bytes).unwrap()), &options);
        let mut direct: Governor = governor(&sys, options.clone());
        for (k, x) in states(4, 300, 9).iter().enumerate() {
            let r_star = [0.0, 1e-3, -0.5][k % 3];
            let a = from_bundle.step(x, r_star);
            let b = direct.step(x, r_star);
            assert!(same_bits(a.r, b.r) && same_bits(a.alpha, b.alpha));
            assert!(same_bits(a.r_opt, b.r_opt));
            assert_eq!(a.status, b.status as i32);
            assert_eq!(a.guarantee, b.guarantee as i32);
        }
        from_bundle.reset(0.25).unwrap();
        direct.reset(0.25).unwrap();
        let x = [f64::NAN; 4];
        assert_eq!(from_bundle.step(&x, 0.0).r, direct.step(&x, 0.0).r);
        assert!(from_bundle.reset(f64::NAN).is_err());
    }
}

#[test]
fn loaded_command_governor_decides_bit_for_bit_like_a_direct_one() {
    let c = cmd();
    let bytes = command_bytes(&c);
    let view = parse(&bytes).unwrap();
    assert_eq!(view.kind(), Kind::Command);
    assert_eq!((view.n(), view.nz(), view.rows()), (4, 8, 40));
    assert_eq!(bundle::command_options(&view), cmd_options());
    assert_eq!(bundle::command_data(&view), c.data);
    assert_eq!(bundle::check_data(&view), None);
    assert_eq!(view.r0(), 1e-4);
    let mut from_bundle = load(&bytes).unwrap().governor;
    assert!(matches!(from_bundle, AnyGovernor::Command(_)));
    let mut direct = CommandGovernor::new(c.data(), cmd_options()).unwrap();
    let mut statuses = [0usize; 5];
    for (k, x) in states(4, 300, 21).iter().enumerate() {
        let r_star = [0.0, 1e-3, -0.5][k % 3];
        let a = from_bundle.step(x, r_star);
        let b = direct.step(x, r_star);
        assert!(same_bits(a.r, b.r), "{a:?} {b:?}");
        assert!(same_bits(a.r_opt, b.r_c));
        assert!(same_bits(a.alpha, b.u / 6.0));
        assert!(a.alpha.abs() <= 1.0 + 1e-12);
        statuses[a.status as usize] += 1;
        let state_ok = x.len() == 4 && x.iter().all(|v| v.is_finite());
        assert_eq!(a.guarantee, if state_ok { 1 } else { 2 });
    }
    assert_eq!(statuses[2], 2, "the two bad states are invalid input");
    assert_eq!(
        statuses[3], 0,
        "the command governor never reports inadmissible"
    );
    assert!(statuses[0] > 0);
}

#[test]
fn certified_command_bundle_decides_bit_for_bit_like_with_check() {
    let c = cmd();
    let k = chk(&c);
    let bytes = certified_bytes(&c, &k);
    let plain = command_bytes(&c);
    let view = parse(&bytes).unwrap();
    assert!(view.has_check() && !parse(&plain).unwrap().has_check());
    assert_eq!((view.check_outputs(), view.terminal_rows()), (3, 6));
    assert_ne!(view.design_id(), parse(&plain).unwrap().design_id());
    assert_eq!(bundle::command_data(&view), c.data);
    assert_eq!(bundle::check_data(&view).as_ref(), Some(&k));
    for (t, want) in [(tag::CZ, &k.cz), (tag::HI, &k.hi), (tag::TH, &k.th)] {
        let got: Vec<f64> = view.reals(t).unwrap().iter().collect();
        assert_eq!(&got, want);
    }
    let blocks: Vec<i64> = view.ints(tag::BLOCK_OF).unwrap().iter().collect();
    assert_eq!(
        blocks,
        k.block_of.iter().map(|&b| i64::from(b)).collect::<Vec<_>>()
    );
    let mut from_bundle = load(&bytes).unwrap().governor;
    match &from_bundle {
        AnyGovernor::Command(g) => assert!(g.certifies()),
        _ => panic!("not a command governor"),
    }
    let mut direct =
        CommandGovernor::with_check(c.data(), Some(k.as_data()), cmd_options()).unwrap();
    let mut seen = [0usize; 3];
    let xs = states(4, 300, 21);
    for (i, x) in xs.iter().enumerate() {
        // Runs of the same state let a certified plan be followed (the shifted path) too.
        let r_star = [0.0, 1e-3, -0.5][(i / 4) % 3];
        for _ in 0..2 {
            let a = from_bundle.step(x, r_star);
            let b = direct.step(x, r_star);
            assert!(same_bits(a.r, b.r), "{a:?} {b:?}");
            assert!(same_bits(a.r_opt, b.r_c) && same_bits(a.alpha, b.u / 6.0));
            let want = match b.guarantee {
                CommandGuarantee::AllFuture => 0,
                CommandGuarantee::CurrentSample => 1,
                CommandGuarantee::None => 2,
            };
            assert_eq!(a.guarantee, want, "state {i}");
            seen[a.guarantee as usize] += 1;
        }
        if let AnyGovernor::Command(g) = &from_bundle {
            assert_eq!(g.certified_plan(), direct.certified_plan());
        }
    }
    assert!(seen[0] > 0, "no certified plan: {seen:?}");
    assert!(seen[1] + seen[2] > 0, "every plan certified: {seen:?}");
    // Invalid input of a certifying governor: none (its limits beyond |u| are not kept).
    assert_eq!(from_bundle.step(&[0.0; 4], f64::NAN).guarantee, 2);
}

#[test]
fn certification_sections_are_all_or_none_and_checked() {
    let c = cmd();
    let k = chk(&c);
    let bytes = certified_bytes(&c, &k);
    let mut cases = without_each(
        &bytes,
        &[
            (tag::CHK_A, "chk_a"),
            (tag::DZ, "dz"),
            (tag::BLOCK_OF, "block_of"),
            (tag::TG, "tg"),
            (tag::CHK_REAL, "chk_real"),
        ],
    );
    let option = |e: &BundleError| matches!(e, BundleError::Option(_));
    let at = section_at(&bytes, tag::BLOCK_OF);
    let bad = forged(&bytes, |b| {
        b[at..at + 4].copy_from_slice(&8u32.to_le_bytes())
    });
    cases.push(case("block_of = nz", bad, Like(option)));
    let at = section_at(&bytes, tag::LO);
    let bad = forged(&bytes, |b| put(b, at, 7.0));
    let limit = |e: &BundleError| matches!(e, BundleError::Limit(_));
    cases.push(case("lo > hi", bad, Like(limit)));
    let at = section_at(&bytes, tag::CHK_REAL);
    for (i, v) in [(0, -1e-12), (0, 1e-3), (1, 0.5)] {
        let bad = forged(&bytes, |b| put(b, at + 8 * i, v));
        cases.push(case(format!("tol {i} = {v}"), bad, Like(option)));
    }
    for (t, name) in [(tag::CZ, "cz"), (tag::TM, "tm"), (tag::CHK_B, "chk_b")] {
        let at = section_at(&bytes, t);
        let bad = forged(&bytes, |b| put(b, at, f64::NAN));
        cases.push(case(
            format!("{name}[0] = NaN"),
            bad,
            Is(BundleError::NonFinite(name)),
        ));
    }
    assert_refused(cases);
    // The writer checks the shapes against p, rows_T and n.
    let mut short = chk(&c);
    short.te.pop();
    let err = write_command_certified(
        &c.design(cmd_options(), &[]),
        Some(&short.as_data()),
        None,
        Precision::F64,
    )
    .unwrap_err();
    assert_eq!(err, BundleError::Dimension("te"));
}

/// A stable loop of a 2-state plant model and a 2-state controller, as blocks, and the closed
/// loop's A and B they form (`A = [[Ap - Bp Dc Cp, Bp Cc], [-Bc Cp, Ac]]`, `B = [Bp Dc; Bc]`).
struct Blocks {
    ac: Vec<f64>,
    bc: Vec<f64>,
    cc: Vec<f64>,
    dc: f64,
    ap: Vec<f64>,
    bp: Vec<f64>,
    cp: Vec<f64>,
    a: Vec<f64>,
    b: Vec<f64>,
}

fn blocks() -> Blocks {
    let (ap, bp, cp) = (vec![0.5, 0.1, 0.0, 0.4], vec![0.05, 0.1], vec![1.0, 0.0]);
    let (ac, bc, cc, dc) = (
        vec![0.3, 0.0, 0.1, 0.2],
        vec![0.2, -0.1],
        vec![0.4, 0.3],
        0.7,
    );
    let n = 4;
    let mut a = vec![0.0; n * n];
    for i in 0..2 {
        for j in 0..2 {
            a[i * n + j] = ap[i * 2 + j] - bp[i] * dc * cp[j];
            a[i * n + 2 + j] = bp[i] * cc[j];
            a[(2 + i) * n + j] = -bc[i] * cp[j];
            a[(2 + i) * n + 2 + j] = ac[i * 2 + j];
        }
    }
    let b = vec![bp[0] * dc, bp[1] * dc, bc[0], bc[1]];
    Blocks {
        ac,
        bc,
        cc,
        dc,
        ap,
        bp,
        cp,
        a,
        b,
    }
}

fn loop_view(k: &Blocks) -> LoopBlocks<'_> {
    LoopBlocks {
        ac: &k.ac,
        bc: &k.bc,
        cc: &k.cc,
        dc: k.dc,
        ap: &k.ap,
        bp: &k.bp,
        cp: &k.cp,
    }
}

#[test]
fn loop_blocks_round_trip_and_must_form_the_closed_loop() {
    let sys = system(4, 12, 3);
    let f = Flat::of(&sys);
    let k = blocks();
    let o = Options::default();
    let design = ScalarDesign {
        a: &k.a,
        b: &k.b,
        ..f.design(&o, PROV)
    };
    let bytes = write_scalar_with(&design, Precision::F64, Some(&loop_view(&k))).unwrap();
    let plain = write_scalar(&design, Precision::F64).unwrap();
    let view = parse(&bytes).unwrap();
    assert!(view.has_loop_blocks() && !parse(&plain).unwrap().has_loop_blocks());
    assert_eq!((view.plant_states(), view.controller_states()), (2, 2));
    for (t, want) in [
        (tag::CTRL_AC, &k.ac),
        (tag::PLANT_B, &k.bp),
        (tag::CTRL_CC, &k.cc),
    ] {
        let got: Vec<f64> = view.reals(t).unwrap().iter().collect();
        assert_eq!(&got, want);
    }
    // The blocks do not change a decision, but they are part of what the ID names.
    assert_ne!(view.design_id(), parse(&plain).unwrap().design_id());
    let (mut a, mut b) = (
        load(&bytes).unwrap().governor,
        load(&plain).unwrap().governor,
    );
    for x in states(4, 50, 3) {
        assert_eq!(a.step(&x, 0.0), b.step(&x, 0.0));
    }
    // All or none; their states add up to n; they must form A and B.
    let mut cases = without_each(
        &bytes,
        &[(tag::CTRL_DC, "ctrl_dc"), (tag::PLANT_A, "plant_a")],
    );
    let not_formed = |e: &BundleError| matches!(e, BundleError::Design(_));
    let at = section_at(&bytes, tag::CTRL_AC);
    let bad = forged(&bytes, |b| put(b, at, 0.31));
    cases.push(case("Ac != A's block", bad, Like(not_formed)));
    let at = section_at(&bytes, tag::PLANT_B);
    let bad = forged(&bytes, |b| put(b, at + 8, 0.1 * (1.0 + 1e-6)));
    cases.push(case("Bp != A's block", bad, Like(not_formed)));
    assert_refused(cases);
    let mut wrong = blocks();
    wrong.dc = 0.8;
    let err = write_scalar_with(&design, Precision::F64, Some(&loop_view(&wrong))).unwrap_err();
    assert!(matches!(err, BundleError::Design(_)), "{err}");
    let mut short = blocks();
    short.bc.pop();
    short.cc.pop();
    short.ac.truncate(1);
    let err = write_scalar_with(&design, Precision::F64, Some(&loop_view(&short))).unwrap_err();
    assert!(matches!(err, BundleError::Dimension(_)), "{err}");
}

#[test]
fn design_id_names_the_decisions_not_the_provenance() {
    let sys = system(4, 12, 3);
    let f = Flat::of(&sys);
    let o = Options::default();
    let base = f.design(&o, PROV);
    let id = |d: &ScalarDesign<'_>| {
        let bytes = write_scalar(d, Precision::F64).unwrap();
        parse(&bytes).unwrap().design_id()
    };
    let other_prov = ScalarDesign {
        provenance: &[("note", "same design")],
        ..base
    };
    assert_eq!(id(&base), id(&other_prov));
    let mut m2 = f.m.clone();
    m2[5] *= 1.0 + f64::EPSILON;
    assert_ne!(id(&base), id(&ScalarDesign { m: &m2, ..base }));
    let o2 = Options {
        r0: 1e-9,
        ..Options::default()
    };
    assert_ne!(
        id(&base),
        id(&ScalarDesign {
            options: &o2,
            ..base
        })
    );
    let bytes32 = bundle::write_scalar_f32(&base, &[2.0; 4]).unwrap().0;
    assert_ne!(id(&base), parse(&bytes32).unwrap().design_id());
}

#[test]
fn every_flipped_byte_is_refused() {
    let c = cmd();
    for bytes in [
        paper_like().1,
        command_bytes(&c),
        certified_bytes(&c, &chk(&c)),
    ] {
        for i in 0..bytes.len() {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut bad = bytes.clone();
                bad[i] ^= mask;
                let err = load(&bad).expect_err("a corrupted bundle loaded");
                let named = match i {
                    0..=7 => matches!(err, BundleError::BadMagic),
                    8..=9 => matches!(err, BundleError::Version { .. }),
                    12..=15 => matches!(err, BundleError::Length { .. } | BundleError::Crc { .. }),
                    _ => matches!(err, BundleError::Crc { .. }),
                };
                assert!(named, "byte {i} ^ {mask:#x}: {err}");
            }
        }
    }
}

#[test]
fn every_truncation_is_refused() {
    let (_, bytes) = paper_like();
    for len in 0..bytes.len() {
        let err = parse(&bytes[..len]).expect_err("a truncated bundle parsed");
        assert!(
            matches!(
                err,
                BundleError::TooShort { .. } | BundleError::Length { .. }
            ),
            "len {len}: {err}"
        );
    }
    let mut longer = bytes.clone();
    longer.push(0);
    assert!(matches!(parse(&longer), Err(BundleError::Length { .. })));
    assert_eq!(
        parse(b"not a bundle at all").unwrap_err(),
        BundleError::BadMagic
    );
}

/// What the loader must refuse a corrupted bundle with.
enum Refusal {
    /// Exactly this error.
    Is(BundleError),
    /// An error of this kind (its details depend on where the damage lands).
    Like(fn(&BundleError) -> bool),
}

use Refusal::{Is, Like};

/// One corrupted bundle: what was done to it (named when it fails), its bytes, its refusal.
struct Case {
    what: String,
    bytes: Vec<u8>,
    want: Refusal,
}

fn case(what: impl Into<String>, bytes: Vec<u8>, want: Refusal) -> Case {
    Case {
        what: what.into(),
        bytes,
        want,
    }
}

/// Every case is refused by `load` as it must be; a failure names the case.
fn assert_refused(cases: Vec<Case>) {
    assert!(!cases.is_empty());
    for Case { what, bytes, want } in cases {
        match (load(&bytes), want) {
            (Ok(_), _) => panic!("{what}: a corrupted bundle loaded"),
            (Err(err), Is(e)) => assert_eq!(err, e, "{what}"),
            (Err(err), Like(kind)) => assert!(kind(&err), "{what}: {err}"),
        }
    }
}

/// `bytes` with `edit` applied and the ID and CRC recomputed, so the named check must find it.
fn forged(bytes: &[u8], edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut out = bytes.to_vec();
    edit(&mut out);
    seal(&mut out).unwrap();
    out
}

/// Byte offset of the first entry of section `t` in a parsed bundle.
fn section_at(bytes: &[u8], t: u16) -> usize {
    let view = parse(bytes).unwrap();
    let mut at = HEADER_LEN;
    let size = view.precision().size();
    for (tg, ty, count) in view.section_list() {
        if tg == t {
            return at + 8;
        }
        let elem = match ty {
            1 => size,
            2 => 4,
            3 => 8,
            _ => 1,
        };
        at += 8 + (count * elem).div_ceil(8) * 8;
    }
    panic!("no section {t}");
}

fn put(bytes: &mut [u8], at: usize, v: f64) {
    bytes[at..at + 8].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn forged_header_codes_are_named() {
    let (_, bytes) = paper_like();
    let header = |at: usize, v: u8| forged(&bytes, |b| b[at] = v);
    // An edit after sealing without re-sealing the ID is caught by the ID.
    let mut unsealed = bytes.clone();
    put(&mut unsealed, section_at(&bytes, tag::G), 0.5);
    let body = unsealed.len() - 4;
    let crc = bundle::crc32c(&unsealed[..body]);
    unsealed[body..].copy_from_slice(&crc.to_le_bytes());
    assert_refused(vec![
        case("byte 0 = X", header(0, b'X'), Is(BundleError::BadMagic)),
        case(
            "byte 8 = 2",
            header(8, 2),
            Is(BundleError::Version { found: 2 }),
        ),
        case("byte 10 = 3", header(10, 3), Is(BundleError::Precision(3))),
        case("byte 11 = 7", header(11, 7), Is(BundleError::Kind(7))),
        // The kind says command but the sections are a scalar governor's.
        case(
            "kind command, scalar sections",
            header(11, Kind::Command as u8),
            Like(|e| matches!(e, BundleError::Dimension(_))),
        ),
        // Precision says f32 but the arrays are f64: the section sizes no longer add up.
        case(
            "precision f32, f64 arrays",
            header(10, Precision::F32 as u8),
            Like(|e| matches!(e, BundleError::Section(_))),
        ),
        // A dimension that disagrees with the arrays.
        case("n = 5", header(16, 5), Is(BundleError::Dimension("a"))),
        case(
            "n = 0",
            forged(&bytes, |b| b[16..20].copy_from_slice(&0u32.to_le_bytes())),
            Is(BundleError::Dimension("n")),
        ),
        case(
            "g edited, CRC fixed, ID not",
            unsealed,
            Is(BundleError::DesignId),
        ),
    ]);
}

#[test]
fn non_finite_entries_are_named() {
    let (_, bytes) = paper_like();
    let mut cases = Vec::new();
    for (t, name) in [
        (tag::A, "a"),
        (tag::B, "b"),
        (tag::C, "c"),
        (tag::H, "h"),
        (tag::G, "g"),
        (tag::M, "m"),
        (tag::LIMITS, "limits"),
        (tag::OPTIONS_REAL, "options_real"),
    ] {
        for v in [f64::NAN, f64::INFINITY, -1e200] {
            let at = section_at(&bytes, t);
            let bad = forged(&bytes, |b| put(b, at, v));
            cases.push(case(
                format!("{name}[0] = {v}"),
                bad,
                Is(BundleError::NonFinite(name)),
            ));
        }
    }
    let c = command_bytes(&cmd());
    for (t, name) in [
        (tag::CMD_H, "cmd_h"),
        (tag::BX, "bx"),
        (tag::MU_LATE, "mu_late"),
    ] {
        let at = section_at(&c, t);
        let bad = forged(&c, |b| put(b, at + 8, f64::NAN));
        cases.push(case(
            format!("{name}[1] = NaN"),
            bad,
            Is(BundleError::NonFinite(name)),
        ));
    }
    assert_refused(cases);
}

#[test]
fn unstable_loop_is_refused_and_never_built() {
    let (_, bytes) = paper_like();
    let at = section_at(&bytes, tag::A);
    let diagonal = |d: f64| {
        forged(&bytes, |b| {
            for i in 0..4 {
                for j in 0..4 {
                    put(b, at + 8 * (4 * i + j), if i == j { d } else { 0.0 });
                }
            }
        })
    };
    // A = 1.5 I is unstable whatever the rows say.
    let bad = diagonal(1.5);
    assert!(
        parse(&bad).is_ok(),
        "the no-alloc parse cannot see stability"
    );
    match check(&bad).unwrap_err() {
        BundleError::Unstable { radius } => assert!((radius - 1.5).abs() < 1e-12),
        err => panic!("{err}"),
    }
    let unstable = |e: &BundleError| matches!(e, BundleError::Unstable { .. });
    assert_refused(vec![
        case("A = 1.5 I", bad, Like(unstable)),
        // A marginal loop (an integrator left in) too.
        case("A = I", diagonal(1.0), Like(unstable)),
    ]);
    let c = cmd();
    let mut unstable = c.a_loop.clone();
    unstable[0] += 3.0;
    let err = write_command(
        &CommandDesign {
            a: &unstable,
            ..c.design(cmd_options(), &[])
        },
        Precision::F64,
    )
    .unwrap_err();
    assert!(matches!(err, BundleError::Unstable { .. }), "{err}");
}

#[test]
fn limits_must_be_positive() {
    let (_, bytes) = paper_like();
    let mut cases = Vec::new();
    for (t, name) in [(tag::LIMITS, "u_lim"), (tag::SAMPLE, "ts"), (tag::M, "m")] {
        for v in [0.0, -1.0] {
            let at = section_at(&bytes, t);
            let bad = forged(&bytes, |b| put(b, at, v));
            cases.push(case(
                format!("{name} = {v}"),
                bad,
                Is(BundleError::Limit(name)),
            ));
        }
    }
    assert_refused(cases);
    let c = cmd();
    let data = CommandData {
        u_lim: -6.0,
        ..c.data()
    };
    let err = write_command(
        &CommandDesign {
            data,
            ..c.design(cmd_options(), &[])
        },
        Precision::F64,
    )
    .unwrap_err();
    assert_eq!(err, BundleError::Limit("u_lim"));
}

#[test]
fn options_and_layout_are_checked() {
    let (_, bytes) = paper_like();
    let at = section_at(&bytes, tag::OPTIONS);
    let mut cases = Vec::new();
    for (k, v, name) in [
        (1, 2u32, "rbar rule"),
        (2, 3, "alpha rule"),
        (3, 3, "fallback"),
        (4, 27, "current_rows"),
    ] {
        let bad = forged(&bytes, |b| {
            b[at + 4 * k..at + 4 * k + 4].copy_from_slice(&v.to_le_bytes())
        });
        cases.push(case(
            format!("options[{k}] = {v}"),
            bad,
            Is(BundleError::Option(name)),
        ));
    }
    let section = |e: &BundleError| matches!(e, BundleError::Section(_));
    let provenance = |e: &BundleError| matches!(e, BundleError::Provenance(_));
    let first = HEADER_LEN;
    let p = section_at(&bytes, tag::PROVENANCE);
    cases.extend([
        // An unknown section tag, and a section's type changed.
        case(
            "first tag = 99",
            forged(&bytes, |b| b[first] = 99),
            Like(section),
        ),
        case(
            "first type = 2",
            forged(&bytes, |b| b[first + 2] = 2),
            Like(section),
        ),
        // Provenance must be key=value lines.
        case(
            "provenance key 'R...'",
            forged(&bytes, |b| b[p] = b'R'),
            Like(provenance),
        ),
        case(
            "provenance byte 0xff",
            forged(&bytes, |b| b[p] = 0xff),
            Like(provenance),
        ),
    ]);
    assert_refused(cases);
}

#[test]
fn writer_refuses_what_the_loader_would() {
    let sys = system(4, 12, 3);
    let mut f = Flat::of(&sys);
    let o = Options::default();
    let mk = |f: &Flat, prov: &[(&str, &str)]| write_scalar(&f.design(&o, prov), Precision::F64);
    assert_eq!(
        mk(&f, &[("Bad Key", "x")]).unwrap_err(),
        BundleError::Provenance("a key that is not [a-z0-9_]+ (lowercase)")
    );
    assert!(matches!(
        mk(&f, &[("k", "two\nlines")]),
        Err(BundleError::Provenance(_))
    ));
    f.g[3] = f64::NAN;
    assert_eq!(mk(&f, &[]).unwrap_err(), BundleError::NonFinite("g"));
    f.g.pop();
    assert_eq!(mk(&f, &[]).unwrap_err(), BundleError::Dimension("g"));
}

#[test]
fn f32_bundles_hold_certified_rows_and_plain_rounding_is_refused() {
    // Rounding the design's rows to f32 would break the promise: the writer refuses it, and an
    // f32 bundle holds the certified rows (tests/precision.rs checks them and their loading).
    let sys = system(4, 12, 3);
    let f = Flat::of(&sys);
    let o = Options::default();
    let design = f.design(&o, PROV);
    assert!(matches!(
        write_scalar(&design, Precision::F32),
        Err(BundleError::Unsupported(_))
    ));
    let (bytes, rows) = bundle::write_scalar_f32(&design, &[2.0; 4]).unwrap();
    let view = parse(&bytes).unwrap();
    assert_eq!(view.precision(), Precision::F32);
    let h = view.reals(tag::H).unwrap();
    for (i, want) in rows.h.iter().enumerate() {
        assert_eq!(h.get_f32(i).unwrap(), *want);
    }
    assert!(bytes.len() < scalar_bytes(&f, &o, Precision::F64).len());
    assert_eq!(load(&bytes).unwrap().governor.precision(), Precision::F32);
}

#[test]
fn errors_display_what_is_wrong() {
    let msgs = [
        BundleError::BadMagic.to_string(),
        BundleError::Crc {
            stored: 1,
            computed: 2,
        }
        .to_string(),
        BundleError::NonFinite("h").to_string(),
        BundleError::Unstable { radius: 1.5 }.to_string(),
        BundleError::Limit("u_lim").to_string(),
    ];
    assert!(msgs[0].contains("magic"));
    assert!(msgs[1].contains("CRC-32C"));
    assert!(msgs[2].starts_with("h:"));
    assert!(msgs[3].contains("1.5"));
    assert!(msgs[4].starts_with("u_lim"));
}

#[test]
fn crc_is_the_standard_crc32c() {
    // The published check value of CRC-32C (iSCSI), so other implementations can match it.
    assert_eq!(bundle::crc32c(b"123456789"), 0xE306_9283);
}

#[test]
fn seal_stops_at_the_end_of_a_forged_section_count() {
    // Found by the bundle_load fuzz target: `seal` walked a forged section count of up to
    // 2^32 (about 85 s per call in a debug build); past the last byte there is nothing to
    // hash, so it stops there and the sealed bytes are refused by parse as before.
    let (_, bytes) = paper_like();
    let mut out = bytes.clone();
    out[32..36].copy_from_slice(&u32::MAX.to_le_bytes());
    seal(&mut out).unwrap();
    assert!(matches!(parse(&out), Err(BundleError::Section(_))));
    let mut again = bytes.clone();
    seal(&mut again).unwrap();
    assert_eq!(again, bytes, "sealing a sealed bundle changes nothing");
}

/// The solver choice travels in the optional `cmd_solver` section: absent for the default (the
/// bundle's bytes are those without the field), present and read back for the bounds solver,
/// and a loaded governor then decides bit for bit like a direct one with that solver.
#[test]
fn command_solver_round_trips_as_an_optional_section() {
    let c = cmd();
    let default = command_bytes(&c);
    let opts = CommandOptions {
        solver: CommandSolver::Bounds,
        ..cmd_options()
    };
    let bytes = write_command(&c.design(opts, PROV), Precision::F64).unwrap();
    assert!(bytes.len() > default.len());
    let view = parse(&bytes).unwrap();
    assert_eq!(bundle::command_options(&view), opts);
    assert_eq!(
        bundle::command_options(&parse(&default).unwrap()).solver,
        CommandSolver::Penalty
    );
    let mut from_bundle = load(&bytes).unwrap().governor;
    let mut direct = CommandGovernor::new(c.data(), opts).unwrap();
    for (k, x) in states(4, 100, 5).iter().enumerate() {
        let r_star = [0.0, 1e-3, -0.5][k % 3];
        let (a, b) = (from_bundle.step(x, r_star), direct.step(x, r_star));
        assert!(same_bits(a.r, b.r), "{a:?} {b:?}");
    }
}

/// The work budget travels in the optional `cmd_work_budget` section the same way: absent
/// without a budget, present and read back with one, and a loaded governor then decides bit
/// for bit like a direct one with that budget.
#[test]
fn command_work_budget_round_trips_as_an_optional_section() {
    let c = cmd();
    let plain = CommandOptions {
        solver: CommandSolver::Bounds,
        ..cmd_options()
    };
    let without = write_command(&c.design(plain, PROV), Precision::F64).unwrap();
    let opts = CommandOptions {
        work_budget: 3_000,
        ..plain
    };
    let bytes = write_command(&c.design(opts, PROV), Precision::F64).unwrap();
    assert!(bytes.len() > without.len());
    assert_eq!(bundle::command_options(&parse(&bytes).unwrap()), opts);
    assert_eq!(
        bundle::command_options(&parse(&without).unwrap()).work_budget,
        refgov_core::command::NO_WORK_BUDGET
    );
    let AnyGovernor::Command(mut from_bundle) = load(&bytes).unwrap().governor else {
        panic!("not a command governor");
    };
    let mut direct = CommandGovernor::new(c.data(), opts).unwrap();
    for (k, x) in states(4, 100, 5).iter().enumerate() {
        let r_star = [0.0, 1e-3, -0.5][k % 3];
        let (a, b) = (from_bundle.step(x, r_star), direct.step(x, r_star));
        assert!(same_bits(a.r, b.r), "{a:?} {b:?}");
        assert_eq!(from_bundle.work_charged(), direct.work_charged());
        assert!(from_bundle.work_charged().iter().sum::<u32>() <= 3_000);
    }
}
