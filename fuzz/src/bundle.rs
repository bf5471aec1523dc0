//! `bundle_load` (arbitrary bytes into the reader and loader) and `bundle_corrupt` (a valid
//! bundle, damaged: never accepted).

use refgov_core::bundle::{
    check, check_data, command_data, command_options, load, parse, scalar_options, seal, tag,
    write_command_certified, write_scalar_with, BundleError, CommandDesign, Kind, LoopBlocks,
    Precision, ScalarDesign, View,
};
use refgov_core::command::CheckDataOwned;
use refgov_core::INPUT_LIMIT;

use crate::design::{PAPER_COMMAND, PAPER_SCALAR};
use crate::input::Input;

fn reals(view: &View<'_>, t: u16) -> Vec<f64> {
    view.reals(t)
        .map(|r| r.iter().collect())
        .unwrap_or_default()
}

/// The same bundle written again by the one writer from what the reader sees, with its
/// certification and loop blocks when it has them (provenance left out: it is not part of the
/// decisions). The writer validates what it writes.
fn rewrite(view: &View<'_>) -> Result<Vec<u8>, BundleError> {
    let (a, b, c) = (
        reals(view, tag::A),
        reals(view, tag::B),
        reals(view, tag::C),
    );
    let t = |t| reals(view, t);
    let lb = [
        t(tag::CTRL_AC),
        t(tag::CTRL_BC),
        t(tag::CTRL_CC),
        t(tag::CTRL_DC),
        t(tag::PLANT_A),
        t(tag::PLANT_B),
        t(tag::PLANT_C),
    ];
    let blocks = view.has_loop_blocks().then(|| LoopBlocks {
        ac: &lb[0],
        bc: &lb[1],
        cc: &lb[2],
        dc: lb[3].first().copied().unwrap_or(f64::NAN),
        ap: &lb[4],
        bp: &lb[5],
        cp: &lb[6],
    });
    match view.kind() {
        Kind::Scalar => {
            let (h, g, m) = (
                reals(view, tag::H),
                reals(view, tag::G),
                reals(view, tag::M),
            );
            let options = scalar_options(view);
            let design = ScalarDesign {
                a: &a,
                b: &b,
                c: &c,
                h: &h,
                g: &g,
                m: &m,
                options: &options,
                u_lim: view.u_lim(),
                ts: view.ts(),
                provenance: &[],
            };
            write_scalar_with(&design, view.precision(), blocks.as_ref())
        }
        Kind::Command => {
            let data = command_data(view);
            let design = CommandDesign {
                data: data.as_data(),
                options: command_options(view),
                a: &a,
                b: &b,
                c: &c,
                ts: view.ts(),
                provenance: &[],
            };
            let check = check_data(view);
            let check = check.as_ref().map(CheckDataOwned::as_data);
            write_command_certified(&design, check.as_ref(), blocks.as_ref(), view.precision())
        }
    }
}

/// Deterministic probe states for a loaded bundle: entries of many magnitudes, edge values,
/// wrong lengths (xorshift from the CRC, so the same bundle always gets the same probes).
pub(crate) fn probes(n: usize, seed: u32) -> Vec<(Vec<f64>, f64)> {
    let mut s = u64::from(seed) | 1;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let mut bytes = vec![0u8; 1024];
    bytes.iter_mut().for_each(|b| *b = next() as u8);
    let mut inp = Input::new(&bytes);
    (0..10)
        .map(|k| {
            let len = match k {
                8 => 0,
                9 => n + 1,
                _ => n,
            };
            let x = (0..len).map(|_| inp.real(1.0)).collect();
            (x, inp.real(1.0))
        })
        .collect()
}

/// The step contract every loaded governor keeps, whatever its (valid) data; `certified`: a
/// command bundle with the certification (its guarantee may then be AllFuture, or None on a
/// usable state; the step targets check what each promises on the paper's designs).
fn check_step(
    (kind, certified): (Kind, bool),
    n: usize,
    x: &[f64],
    r_star: f64,
    s: &refgov_core::bundle::Step,
) {
    let ctx = || format!("{kind:?} n {n}: x = {x:?}, r_star = {r_star:?} -> {s:?}");
    assert!(
        s.r.is_finite() && s.alpha.is_finite() && s.r_opt.is_finite(),
        "non-finite decision: {}",
        ctx()
    );
    let ok = |v: f64| v.is_finite() && v.abs() <= INPUT_LIMIT;
    let x_ok = x.len() == n && x.iter().all(|&v| ok(v));
    if !(x_ok && ok(r_star)) {
        assert_eq!(s.status, 2, "invalid input not reported: {}", ctx());
    }
    match kind {
        Kind::Scalar => {
            assert!((0..=3).contains(&s.status), "status: {}", ctx());
            assert!((0..=2).contains(&s.guarantee), "guarantee: {}", ctx());
            if s.status == 2 {
                assert_eq!(s.guarantee, 2, "{}", ctx());
            }
        }
        Kind::Command if certified => {
            assert!([0, 1, 2, 4].contains(&s.status), "status: {}", ctx());
            assert!((0..=2).contains(&s.guarantee), "guarantee: {}", ctx());
            if s.status == 2 || !x_ok {
                assert_eq!(s.guarantee, 2, "{}", ctx());
            }
        }
        Kind::Command => {
            assert!([0, 1, 2, 4].contains(&s.status), "status: {}", ctx());
            assert_eq!(
                s.guarantee,
                if x_ok { 1 } else { 2 },
                "guarantee: {}",
                ctx()
            );
        }
    }
}

/// Everything a reader may do with `bytes`: parse, check and load agree; an accepted bundle
/// re-validates, reads without panicking, is written again identically in its decisions by
/// the writer, and its governor steps with finite, in-range decisions.
pub fn check_bytes(bytes: &[u8]) {
    let parsed = parse(bytes);
    let checked = check(bytes);
    let loaded = load(bytes);
    let view = match (&parsed, &checked) {
        (Err(p), c) => {
            assert_eq!(c.as_ref().err(), Some(p), "check disagrees with parse");
            assert_eq!(loaded.as_ref().err(), Some(p), "load disagrees with parse");
            // Every error names what is wrong (and formats without panicking).
            assert!(!p.to_string().is_empty());
            return;
        }
        (Ok(v), Err(e)) => {
            assert!(matches!(e, BundleError::Unstable { .. }), "check: {e:?}");
            assert_eq!(loaded.as_ref().err(), Some(e), "load disagrees with check");
            assert!(!e.to_string().is_empty());
            v
        }
        (Ok(v), Ok(_)) => v,
    };
    // Accepted by parse: it re-validates to the same thing and every accessor is safe.
    let again = parse(view.bytes()).expect("an accepted bundle parses again");
    assert_eq!(again.design_id(), view.design_id());
    assert_eq!(view.len(), bytes.len());
    assert_eq!(
        view.crc(),
        u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap())
    );
    assert!(view.u_lim() > 0.0 && view.u_lim().is_finite());
    assert!(view.ts() > 0.0 && view.ts().is_finite());
    let listed = view.section_list().count();
    assert_eq!(listed, view.sections());
    for (t, _, count) in view.section_list() {
        if let Some(r) = view.reals(t) {
            assert_eq!(r.len(), count);
            assert!(r.iter().all(f64::is_finite), "non-finite real in {t}");
        }
    }
    let _ = view.provenance().count();
    let hex = view.design_id().hex();
    assert!(hex[..32].iter().all(u8::is_ascii_hexdigit) && hex[32] == 0);
    if checked.is_err() {
        return;
    }
    if view.precision() == Precision::F32 {
        // f32 bundles carry certified rows the f64 writer does not make: load and step only.
        if let Ok(loaded) = loaded {
            let mut gov = loaded.governor;
            assert_eq!(gov.precision(), Precision::F32);
            for (x, r_star) in probes(view.n(), view.crc()) {
                let s = gov.step(&x, r_star);
                check_step((view.kind(), view.has_check()), view.n(), &x, r_star, &s);
                let x32: Vec<f32> = x.iter().map(|&v| v as f32).collect();
                let s = gov.step_f32(&x32, r_star as f32);
                assert!(s.r.is_finite() && s.alpha.is_finite() && s.r_opt.is_finite());
                assert!((0..=3).contains(&s.status) && (0..=2).contains(&s.guarantee));
            }
        }
        return;
    }
    // Accepted by check: the writer writes the same design again (it validates with load
    // too), so the writer and the loader agree on what is acceptable.
    let written = rewrite(view);
    let loaded = match (loaded, written) {
        (Ok(l), Ok(w)) => (l, w),
        // The governor's own constructor may refuse data the format cannot judge (e.g. a
        // Hessian that is not positive definite); the writer then refuses it the same way.
        (Err(BundleError::Design(e)), Err(BundleError::Design(f))) => {
            assert_eq!(e, f, "load and the writer refuse differently");
            return;
        }
        (l, w) => panic!(
            "load and the writer disagree: load {:?}, writer {:?}",
            l.err(),
            w.err()
        ),
    };
    let (loaded, written) = loaded;
    assert_eq!(loaded.id, view.design_id());
    assert_eq!(loaded.governor.kind(), view.kind());
    assert_eq!(loaded.governor.n(), view.n());
    let mut gov = loaded.governor;
    let mut twin = load(&written).expect("a written bundle loads").governor;
    for (x, r_star) in probes(view.n(), view.crc()) {
        let s = gov.step(&x, r_star);
        check_step((view.kind(), view.has_check()), view.n(), &x, r_star, &s);
        let t = twin.step(&x, r_star);
        assert_eq!(
            (s.r.to_bits(), s.alpha.to_bits(), s.r_opt.to_bits()),
            (t.r.to_bits(), t.alpha.to_bits(), t.r_opt.to_bits()),
            "the rewritten bundle decides differently"
        );
        assert_eq!((s.status, s.guarantee), (t.status, t.guarantee));
    }
    assert!(gov.reset(f64::NAN).is_err());
    assert!(gov.reset(0.0).is_ok());
}

/// Fuzz body: arbitrary bytes into `bundle::parse`, `check` and `load`. The first byte is a
/// mode: bit 0 set fixes the declared length and re-seals the rest (design ID and CRC
/// recomputed), so the fuzzer gets past the integrity checks into the structural and numeric
/// ones; bit 0 clear takes the rest as it is.
pub fn bundle_load(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        check_bytes(data);
        return;
    };
    let mut bytes = rest.to_vec();
    if mode & 1 == 1 && bytes.len() >= 60 {
        let len = bytes.len() as u32;
        bytes[12..16].copy_from_slice(&len.to_le_bytes());
        seal(&mut bytes).expect("long enough to seal");
    }
    check_bytes(&bytes);
}

/// Byte ranges a scattered edit may touch: the header up to the design ID and the sections,
/// not the design ID and not the CRC trailer (rewriting those to match is re-sealing, which
/// makes a new valid bundle, not a corrupt one).
fn scatter_offset(len: usize, v: u32) -> usize {
    let span = 40 + (len - 4 - 56);
    let k = v as usize % span;
    if k < 40 {
        k
    } else {
        56 + (k - 40)
    }
}

/// Fuzz body: "no corrupt bundle accepted". A valid bundle (the paper's scalar or command
/// design) damaged by the input; unless the bytes are unchanged, parse and load must refuse
/// it. Damage classes (first byte after the seed choice):
/// - 0: one burst, 1..=4 consecutive bytes overwritten anywhere (CRC-32C detects every burst
///   of at most 32 bits: refusal is certain);
/// - 1: 1..=3 bit flips anywhere (CRC-32C has Hamming distance >= 4 at these lengths:
///   certain);
/// - 2: a length change (truncation, extension, insertion, deletion) with the header's
///   length field untouched (the length check: certain);
/// - 3: up to 16 bytes overwritten anywhere outside the design ID and the CRC (refused unless
///   CRC-32C collides, 2^-32, and then the design ID too unless the edit is in the
///   provenance).
pub fn bundle_corrupt(data: &[u8]) {
    let mut inp = Input::new(data);
    let original: &[u8] = if inp.u8().is_multiple_of(2) {
        PAPER_SCALAR
    } else {
        PAPER_COMMAND
    };
    let len = original.len();
    let mut bytes = original.to_vec();
    let class = inp.u8() % 4;
    match class {
        0 => {
            let at = inp.u32() as usize % len;
            let width = 1 + usize::from(inp.u8() % 4);
            for b in bytes.iter_mut().skip(at).take(width) {
                *b = inp.u8();
            }
        }
        1 => {
            for _ in 0..1 + inp.u8() % 3 {
                let bit = inp.u32() as usize % (8 * len);
                bytes[bit / 8] ^= 1 << (bit % 8);
            }
        }
        2 => {
            let at = inp.u32() as usize % (len + 1);
            let count = 1 + usize::from(inp.u16()) % len;
            match inp.u8() % 4 {
                0 => bytes.truncate(at),
                1 => bytes.extend((0..count).map(|_| inp.u8())),
                2 => {
                    let chunk: Vec<u8> = (0..count).map(|_| inp.u8()).collect();
                    bytes.splice(at..at, chunk);
                }
                _ => {
                    let end = (at + count).min(len);
                    bytes.drain(at..end);
                }
            }
        }
        _ => {
            for _ in 0..1 + inp.u8() % 16 {
                let at = scatter_offset(len, inp.u32());
                bytes[at] = inp.u8();
            }
        }
    }
    let parsed = parse(&bytes);
    if bytes == original {
        let view = parsed.expect("the unchanged bundle parses");
        let loaded = load(&bytes).expect("the unchanged bundle loads");
        assert_eq!(loaded.id, view.design_id());
    } else {
        // load runs parse first (bundle_load checks that they agree), so a parse refusal is a
        // load refusal; load itself runs only if parse accepted (a finding either way).
        assert!(
            parsed.is_err(),
            "a corrupt bundle was accepted by parse (class {class}): load gives {:?}",
            load(&bytes).err()
        );
    }
}
