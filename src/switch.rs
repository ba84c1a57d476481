//! Per-thread switches: a reuse or a faster path of this thread turned off
//! while a closure runs, for the benches' baselines and the tests'
//! references. Results never depend on them (each switch's tests say so).

use std::cell::Cell;
use std::thread::LocalKey;

/// Run `f` with this thread's `switch` set to `value`, and put it back
/// however `f` ends (a panic included: a pool's threads outlive it).
pub fn with<R>(switch: &'static LocalKey<Cell<bool>>, value: bool, f: impl FnOnce() -> R) -> R {
    struct Restore(&'static LocalKey<Cell<bool>>, bool);
    impl Drop for Restore {
        fn drop(&mut self) {
            self.0.with(|s| s.set(self.1));
        }
    }
    let _restore = Restore(switch, switch.with(|s| s.replace(value)));
    f()
}

#[cfg(test)]
mod tests {
    use super::*;

    thread_local! {
        static FLAG: Cell<bool> = const { Cell::new(false) };
    }

    #[test]
    fn a_switch_is_set_inside_and_put_back_after_a_panic_too() {
        assert!(with(&FLAG, true, || FLAG.with(Cell::get)));
        assert!(!FLAG.with(Cell::get));
        let caught = std::panic::catch_unwind(|| with(&FLAG, true, || panic!("inside")));
        assert!(caught.is_err());
        assert!(!FLAG.with(Cell::get), "put back after the panic");
        // Nested: the inner restores the outer's value.
        with(&FLAG, true, || {
            with(&FLAG, false, || assert!(!FLAG.with(Cell::get)));
            assert!(FLAG.with(Cell::get));
        });
    }
}
