//! Prints a hash of every decision's bits (r, u, iterations) over the exported command runs
//! (`benches/data/command.json` and `command_10khz.json`, both budgets, two cycles each, reset
//! at each cycle start): run it from two builds (e.g. the default one and one with
//! `RUSTFLAGS="-C target-cpu=x86-64-v3"`, docs/performance.md "The deployment build") and compare
//! the lines; equal lines mean the same decisions bit for bit.

use refgov_benches::CommandBench;

fn main() {
    for file in ["command.json", "command_10khz.json"] {
        let path = format!("{}/data/{file}", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let b = CommandBench::parse(&text).unwrap_or_else(|e| panic!("{path}: {e}"));
        let n = b.n;
        for run in &b.runs {
            let mut gov = b.governor(run.max_iter);
            // FNV-1a over the 64-bit words.
            let mut h: u64 = 0xcbf2_9ce4_8422_2325;
            let mut mix = |v: u64| {
                h ^= v;
                h = h.wrapping_mul(0x0000_0100_0000_01b3);
            };
            for _cycle in 0..2 {
                gov.reset(0.0).expect("reset");
                for k in 0..run.r.len() {
                    let d = gov.step(&run.states[k * n..(k + 1) * n], 0.0);
                    mix(d.r.to_bits());
                    mix(d.u.to_bits());
                    mix(u64::from(d.iterations));
                }
            }
            println!("{file} {} {h:016x}", run.name);
        }
    }
}
