//! The C-entry-point fuzz body (`refgov_capi::fuzzing::c_entry_points`) on stable Rust, in the
//! test command: a few thousand generated inputs (arbitrary bytes as bundles, edited copies of
//! the paper's bundles through `refgov_open` and `refgov_open_in` at exact, short and
//! misaligned sizes, and arbitrary states, lengths and references stepped through
//! `refgov_step` on both paper designs). The long libFuzzer runs are in docs/fuzz.md; this
//! smoke needs neither nightly nor cargo-fuzz.
use refgov_capi::fuzzing::{c_entry_points, COMMAND, SCALAR};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn bytes(&mut self, len: usize) -> Vec<u8> {
        (0..len).map(|_| self.next() as u8).collect()
    }
}

#[test]
fn arbitrary_bytes_as_bundles() {
    let mut rng = Rng(1);
    for k in 0..1500 {
        let len = (rng.next() % 600) as usize;
        let mut input = rng.bytes(len);
        if let Some(m) = input.first_mut() {
            *m &= !2; // modes 0, 1: the bytes are the bundle
        }
        if k % 3 == 0 && input.len() > 9 {
            input[1..9].copy_from_slice(b"RGOVBNDL"); // past the magic check
        }
        c_entry_points(&input);
    }
}

#[test]
fn edited_paper_bundles() {
    let mut rng = Rng(2);
    for k in 0..300 {
        let base = if k % 2 == 0 { SCALAR } else { COMMAND };
        let mut b = base.to_vec();
        for _ in 0..1 + rng.next() % 3 {
            let at = (rng.next() as usize) % b.len();
            b[at] ^= 1 << (rng.next() % 8);
        }
        let mode = (rng.next() as u8) & !3 & 0xfd; // modes 0/4/8/..: bytes as bundle
        let mut input = vec![mode];
        input.extend_from_slice(&b);
        c_entry_points(&input);
    }
}

#[test]
fn arbitrary_steps_on_both_designs() {
    let mut rng = Rng(3);
    for k in 0..400 {
        let mode = [2u8, 3][k % 2] | ((rng.next() as u8) & 0x1c);
        let len = (rng.next() % 800) as usize;
        let mut input = vec![mode];
        input.extend(rng.bytes(len));
        c_entry_points(&input);
    }
}
