//! Writes one deliberately broken bundle per bundle status, for the C test (tests/c/).
//!
//! `bad_bundles SCALAR.bundle COMMAND.bundle OUTDIR` writes `OUTDIR/NAME.bundle` for every case
//! and `OUTDIR/manifest.txt` with lines `STATUS NAME`: the status `refgov_open` must return.
//! The same cases are checked from Rust in tests/capi.rs (this file is included there).
#![allow(dead_code)]

use refgov_capi::*;
use refgov_core::bundle::{crc32c, seal, tag, HEADER_LEN, TRAILER_LEN};

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

fn put_u32(b: &mut [u8], at: usize, v: u32) {
    b[at..at + 4].copy_from_slice(&v.to_le_bytes());
}

/// `(offset of the section header, payload length incl. padding, tag, count)` of each section.
fn sections(b: &[u8]) -> Vec<(usize, usize, u16, usize)> {
    let mut out = Vec::new();
    let mut at = HEADER_LEN;
    let f32_bundle = b[10] == 2;
    for _ in 0..u32_at(b, 32) {
        let t = u16::from_le_bytes([b[at], b[at + 1]]);
        let size = match b[at + 2] {
            1 if f32_bundle => 4,
            1 | 3 => 8,
            2 => 4,
            _ => 1,
        };
        let count = u32_at(b, at + 4) as usize;
        let payload = (count * size).div_ceil(8) * 8;
        out.push((at, payload, t, count));
        at += 8 + payload;
    }
    out
}

fn payload_at(b: &[u8], t: u16) -> usize {
    let s = sections(b)
        .into_iter()
        .find(|s| s.2 == t)
        .expect("section present");
    s.0 + 8
}

fn resealed(mut b: Vec<u8>, edit: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    edit(&mut b);
    seal(&mut b).unwrap();
    b
}

fn drop_section(mut b: Vec<u8>, t: u16) -> Vec<u8> {
    let (at, payload, _, _) = sections(&b).into_iter().find(|s| s.2 == t).unwrap();
    b.drain(at..at + 8 + payload);
    let count = u32_at(&b, 32) - 1;
    put_u32(&mut b, 32, count);
    let len = b.len() as u32;
    put_u32(&mut b, 12, len);
    seal(&mut b).unwrap();
    b
}

/// Every broken-bundle case: `(status refgov_open must give, name, bytes)`.
pub fn cases(scalar: &[u8], command: &[u8]) -> Vec<(refgov_status, &'static str, Vec<u8>)> {
    let s = scalar.to_vec();
    let c = command.to_vec();
    let body = s.len() - TRAILER_LEN;
    let mut v: Vec<(refgov_status, &'static str, Vec<u8>)> = vec![
        (REFGOV_ERR_BUNDLE_TOO_SHORT, "too_short", s[..20].to_vec()),
        (REFGOV_ERR_BUNDLE_TOO_SHORT, "empty", Vec::new()),
        (REFGOV_ERR_BUNDLE_MAGIC, "magic", {
            let mut b = s.clone();
            b[0] ^= 0x20;
            b
        }),
        (REFGOV_ERR_BUNDLE_VERSION, "version", {
            let mut b = s.clone();
            b[8] = 99;
            b
        }),
        (
            REFGOV_ERR_BUNDLE_LENGTH,
            "truncated",
            s[..s.len() - 8].to_vec(),
        ),
        (REFGOV_ERR_BUNDLE_LENGTH, "padded", {
            let mut b = s.clone();
            b.extend_from_slice(&[0; 8]);
            b
        }),
        (REFGOV_ERR_BUNDLE_CRC, "bit_flip", {
            let mut b = s.clone();
            b[body - 9] ^= 0x01;
            b
        }),
        (REFGOV_ERR_BUNDLE_CRC, "crc", {
            let mut b = s.clone();
            b[body] ^= 0x80;
            b
        }),
        (
            REFGOV_ERR_BUNDLE_KIND,
            "kind",
            resealed(s.clone(), |b| b[11] = 7),
        ),
        (
            REFGOV_ERR_BUNDLE_PRECISION,
            "precision",
            resealed(s.clone(), |b| b[10] = 9),
        ),
        (
            REFGOV_ERR_BUNDLE_SECTION,
            "reserved",
            resealed(s.clone(), |b| b[36] = 1),
        ),
        (
            REFGOV_ERR_BUNDLE_MISSING,
            "missing",
            drop_section(s.clone(), tag::M),
        ),
        (
            REFGOV_ERR_BUNDLE_DIMENSION,
            "dimension",
            resealed(s.clone(), |b| {
                let n = u32_at(b, 16);
                put_u32(b, 16, n + 1);
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_NON_FINITE,
            "nan",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::H);
                b[at..at + 8].copy_from_slice(&f64::NAN.to_le_bytes());
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_NON_FINITE,
            "infinity",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::A);
                b[at..at + 8].copy_from_slice(&f64::INFINITY.to_le_bytes());
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_LIMIT,
            "limit",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::LIMITS);
                b[at..at + 8].copy_from_slice(&(-1.0f64).to_le_bytes());
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_OPTION,
            "option",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::OPTIONS) + 8; // the alpha rule code
                put_u32(b, at, 99);
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_PROVENANCE,
            "provenance",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::PROVENANCE);
                b[at] = 0xff;
            }),
        ),
        (REFGOV_ERR_BUNDLE_DESIGN_ID, "design_id", {
            let mut b = s.clone();
            b[40] ^= 0x01;
            let crc = crc32c(&b[..body]);
            b[body..].copy_from_slice(&crc.to_le_bytes());
            b
        }),
        (
            REFGOV_ERR_BUNDLE_UNSTABLE,
            "unstable",
            resealed(s.clone(), |b| {
                let at = payload_at(b, tag::A);
                let n = u32_at(b, 16) as usize;
                for k in 0..n * n {
                    let p = at + 8 * k;
                    let v = f64::from_le_bytes(b[p..p + 8].try_into().unwrap());
                    b[p..p + 8].copy_from_slice(&(v * 100.0).to_le_bytes());
                }
            }),
        ),
        (
            REFGOV_ERR_BUNDLE_DESIGN,
            "design",
            resealed(c.clone(), |b| {
                // Negative definite cost Hessian: the command governor's constructor refuses it.
                let at = payload_at(b, tag::CMD_H);
                let nz = u32_at(b, 24) as usize;
                for k in 0..nz * nz {
                    let p = at + 8 * k;
                    let v = f64::from_le_bytes(b[p..p + 8].try_into().unwrap());
                    b[p..p + 8].copy_from_slice(&(-v).to_le_bytes());
                }
            }),
        ),
        (REFGOV_ERR_BUNDLE_CRC, "command_bit_flip", {
            let mut b = c.clone();
            let at = payload_at(&b, tag::CMD_A);
            b[at + 3] ^= 0x10;
            b
        }),
    ];
    v.retain(|case| !case.2.is_empty() || case.1 == "empty");
    v
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() != 4 {
        eprintln!("usage: bad_bundles SCALAR.bundle COMMAND.bundle OUTDIR");
        std::process::exit(2);
    }
    let scalar = std::fs::read(&args[1]).expect("read the scalar bundle");
    let command = std::fs::read(&args[2]).expect("read the command bundle");
    let dir = std::path::Path::new(&args[3]);
    std::fs::create_dir_all(dir).expect("create OUTDIR");
    let mut manifest = String::new();
    for (status, name, bytes) in cases(&scalar, &command) {
        std::fs::write(dir.join(format!("{name}.bundle")), bytes).expect("write a case");
        manifest.push_str(&format!("{status} {name}\n"));
    }
    std::fs::write(dir.join("manifest.txt"), manifest).expect("write the manifest");
}
