//! State kept across fuzz inputs, so that an input pays for a few steps and not for building a
//! governor (opening the paper's command design costs about a millisecond in release and far
//! more under AddressSanitizer). A [`Slot`] holds one session (governors, a closed-loop state)
//! per process; each input continues it, and every [`FRESH_EVERY`] inputs it is built again
//! from the bundle, so the governor's memory spans up to that many inputs.
//!
//! A failure can then depend on earlier inputs, which libFuzzer's crash file alone does not
//! hold. The slot therefore logs the inputs since the session was last built (in a buffer
//! reserved when the session is built: an allocation that outlives an input would make
//! libFuzzer run LeakSanitizer's heap scan after every input, which cost two thirds of the
//! time of the command targets), and a panic
//! writes them as one *replay* input (`RGREPLAY`, then each input as a little-endian u32
//! length and its bytes): the same body, given a replay, builds a fresh session and runs the
//! logged inputs in order, so `cargo fuzz run <target> <replay>` reproduces the failure
//! deterministically (and `cargo fuzz tmin` can shrink it).

use std::cell::Cell;
use std::sync::{Mutex, MutexGuard, Once};

/// Inputs run on one session before it is built again (bounds the replay log too).
pub const FRESH_EVERY: u32 = 128;

/// The first bytes of a replay input.
pub const REPLAY_MAGIC: &[u8; 8] = b"RGREPLAY";

/// Bytes reserved for the log of one session (a longer history builds a new session first).
const LOG_CAPACITY: usize = 1 << 20;

/// One target's session and the inputs it has run since it was built.
pub struct Slot<S> {
    name: &'static str,
    state: Mutex<Option<(S, u32)>>,
    /// The inputs since the session was built, already encoded as a replay input.
    log: Mutex<Vec<u8>>,
}

impl<S> Slot<S> {
    /// An empty slot for target `name` (the session is built on the first input).
    pub const fn new(name: &'static str) -> Self {
        Self {
            name,
            state: Mutex::new(None),
            log: Mutex::new(Vec::new()),
        }
    }
}

type Log = (&'static str, &'static Mutex<Vec<u8>>);

thread_local! {
    /// The log of the slot whose body is running on this thread (read by the panic hook).
    static RUNNING: Cell<Option<Log>> = const { Cell::new(None) };
}

/// Clears [`RUNNING`] when the body returns or unwinds.
struct Running;

impl Drop for Running {
    fn drop(&mut self) {
        RUNNING.with(|r| r.set(None));
    }
}

/// Appends one input to a replay input.
fn append(replay: &mut Vec<u8>, input: &[u8]) {
    replay.extend_from_slice(&(input.len() as u32).to_le_bytes());
    replay.extend_from_slice(input);
}

/// Inputs as one replay input.
pub fn encode_replay(inputs: &[Vec<u8>]) -> Vec<u8> {
    let mut out = REPLAY_MAGIC.to_vec();
    for input in inputs {
        append(&mut out, input);
    }
    out
}

/// The inputs of a replay (a truncated last record is taken as it is).
fn decode_replay(mut rest: &[u8]) -> Vec<&[u8]> {
    let mut inputs = Vec::new();
    while rest.len() >= 4 {
        let len = u32::from_le_bytes(rest[..4].try_into().unwrap()) as usize;
        let body = &rest[4..];
        let (input, tail) = body.split_at(len.min(body.len()));
        inputs.push(input);
        rest = tail;
    }
    inputs
}

/// Where a failure's replay input `bytes` of target `name` is written.
pub fn replay_path(name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325_u64, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    });
    std::env::temp_dir().join(format!("refgov-replay-{name}-{hash:016x}"))
}

/// Writes the running slot's log as a replay file when a body panics (then the previous hook
/// runs: libFuzzer's aborts, the test harness's prints).
fn install_hook() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if let Some((name, log)) = RUNNING.with(Cell::get) {
                if let Ok(log) = log.try_lock() {
                    let bytes: &[u8] = &log;
                    let count = decode_replay(&bytes[REPLAY_MAGIC.len()..]).len();
                    let path = replay_path(name, bytes);
                    match std::fs::write(&path, bytes) {
                        Ok(()) => eprintln!(
                            "{name}: the {} inputs since the session was built, as one replay \
                             input: {} (cargo fuzz run {name} FILE)",
                            count,
                            path.display()
                        ),
                        Err(e) => eprintln!("{name}: could not write the replay input: {e}"),
                    }
                }
            }
            previous(info);
        }));
    });
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

/// Runs `body` on the slot's session with `data`; builds the session with `fresh` on the first
/// input, every [`FRESH_EVERY`] inputs and after a panic. A replay input (see the module docs)
/// runs its inputs on a session of its own.
pub fn run<S>(
    slot: &'static Slot<S>,
    data: &[u8],
    fresh: impl Fn() -> S,
    body: impl Fn(&mut S, &[u8]),
) {
    if let Some(rest) = data.strip_prefix(REPLAY_MAGIC.as_slice()) {
        let mut session = fresh();
        for input in decode_replay(rest) {
            body(&mut session, input);
        }
        return;
    }
    install_hook();
    // A panic while the session was borrowed (the smoke test catches it) leaves it in an
    // unknown state: build it again.
    let poisoned = slot.state.is_poisoned();
    slot.state.clear_poison();
    let mut state = lock(&slot.state);
    if poisoned {
        *state = None;
    }
    let mut log = lock(&slot.log);
    let full = log.len() + 4 + data.len() > LOG_CAPACITY;
    if full || state.as_ref().is_none_or(|(_, k)| *k >= FRESH_EVERY) {
        // Drop the old session before building the new one (peak memory).
        *state = None;
        *state = Some((fresh(), 0));
        if log.capacity() < LOG_CAPACITY.max(REPLAY_MAGIC.len() + 4 + data.len()) {
            *log = Vec::with_capacity(LOG_CAPACITY.max(REPLAY_MAGIC.len() + 4 + data.len()));
        }
        log.clear();
        log.extend_from_slice(REPLAY_MAGIC);
    }
    let Some((session, count)) = state.as_mut() else {
        unreachable!("built above")
    };
    *count += 1;
    append(&mut log, data);
    drop(log);
    RUNNING.with(|r| r.set(Some((slot.name, &slot.log))));
    let _running = Running;
    body(session, data);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn replay_round_trip() {
        let inputs = vec![vec![1, 2, 3], vec![], vec![9; 300]];
        let bytes = encode_replay(&inputs);
        let decoded = decode_replay(&bytes[REPLAY_MAGIC.len()..]);
        assert_eq!(
            decoded,
            inputs.iter().map(Vec::as_slice).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_replay_runs_its_inputs_on_a_fresh_session_in_order() {
        static SLOT: Slot<Vec<u8>> = Slot::new("test");
        let seen = Mutex::new(Vec::new());
        let body = |s: &mut Vec<u8>, d: &[u8]| {
            s.extend_from_slice(d);
            seen.lock().unwrap().push(s.clone());
        };
        run(&SLOT, &[1], Vec::new, body);
        run(&SLOT, &[2], Vec::new, body);
        assert_eq!(seen.lock().unwrap().last().unwrap(), &[1, 2]);
        run(&SLOT, &encode_replay(&[vec![3], vec![4]]), Vec::new, body);
        assert_eq!(seen.lock().unwrap().last().unwrap(), &[3, 4]);
        // The slot's own session went on untouched by the replay.
        run(&SLOT, &[5], Vec::new, body);
        assert_eq!(seen.lock().unwrap().last().unwrap(), &[1, 2, 5]);
        let log = lock(&SLOT.log);
        assert_eq!(decode_replay(&log[REPLAY_MAGIC.len()..]), [[1], [2], [5]]);
    }

    #[test]
    fn a_failure_writes_the_replay_that_reproduces_it() {
        // The body fails once the session has seen a 7 after a 3 (a failure no single input
        // reproduces); the replay file holds the inputs since the session was built.
        static SLOT: Slot<Vec<u8>> = Slot::new("persist-test");
        let body = |s: &mut Vec<u8>, d: &[u8]| {
            s.extend_from_slice(d);
            assert!(!(s.contains(&3) && d == [7]), "found");
        };
        run(&SLOT, &[3], Vec::new, body);
        run(&SLOT, &[4, 4], Vec::new, body);
        let failed = std::panic::catch_unwind(|| run(&SLOT, &[7], Vec::new, body));
        assert!(failed.is_err());
        let replay = encode_replay(&[vec![3], vec![4, 4], vec![7]]);
        let path = replay_path("persist-test", &replay);
        assert_eq!(std::fs::read(&path).unwrap(), replay);
        std::fs::remove_file(&path).unwrap();
        // The single input alone passes on a fresh session; the replay fails.
        run(&SLOT, &[7], Vec::new, body);
        assert!(std::panic::catch_unwind(|| run(&SLOT, &replay, Vec::new, body)).is_err());
    }
}
