//! A second thread that runs one half of a fork-join: the critic's work while the calling thread
//! does the actor's (docs/architecture.md, "Kernels": each network's weights and traces fit one core's 2 MB L2, both do
//! not).
//!
//! [`Partner::join`] is a scoped join: it returns only when both halves are done, so the worker may
//! borrow the caller's data. The worker spins briefly for the next job and then parks; if it has not
//! picked a job up by the time the caller is done with its own half (it is asleep, or the core is
//! busy), the caller runs the job itself — never waiting on a wake-up. Which thread runs a job never
//! changes its arithmetic, so results do not depend on scheduling.

use std::any::Any;
use std::cell::UnsafeCell;
use std::panic::{AssertUnwindSafe, catch_unwind, resume_unwind};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use nn::FlushDenormals;

const IDLE: u8 = 0;
const POSTED: u8 = 1;
const RUNNING: u8 = 2;
const DONE: u8 = 3;
const EXIT: u8 = 4;

/// How long the worker spins for the next job before parking.
const WORKER_SPIN: Duration = Duration::from_micros(50);
/// How long the caller waits for an awake worker to pick its job up before running it itself.
const CALLER_PATIENCE: Duration = Duration::from_micros(5);

type Job = *mut (dyn FnMut() + Send + 'static);

struct Shared {
    state: AtomicU8,
    sleeping: AtomicBool,
    job: UnsafeCell<Option<Job>>,
    panic: UnsafeCell<Option<Box<dyn Any + Send>>>,
}

// SAFETY: `job` and `panic` are only accessed by the thread that owns the current phase of the
// `state` protocol: the caller writes `job` before publishing POSTED (Release); whoever wins the
// POSTED→RUNNING compare-exchange (Acquire) takes it; the worker writes `panic` before DONE (Release)
// and the caller reads it after observing DONE (Acquire).
unsafe impl Sync for Shared {}
// SAFETY: as above; the raw job pointer is only dereferenced under that protocol.
unsafe impl Send for Shared {}

/// The worker thread; dropping it stops the thread.
pub struct Partner {
    shared: Arc<Shared>,
    handle: Option<JoinHandle<()>>,
}

impl std::fmt::Debug for Partner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Partner").finish_non_exhaustive()
    }
}

impl Partner {
    /// Start the worker thread (it sets flush-to-zero for itself, like every learner thread).
    pub fn new() -> std::io::Result<Self> {
        let shared = Arc::new(Shared {
            state: AtomicU8::new(IDLE),
            sleeping: AtomicBool::new(false),
            job: UnsafeCell::new(None),
            panic: UnsafeCell::new(None),
        });
        let s = shared.clone();
        let handle = std::thread::Builder::new().name("learner-critic".into()).spawn(move || worker(&s))?;
        Ok(Self { shared, handle: Some(handle) })
    }

    /// Run `here` on this thread and `there` on the worker (or here, if the worker does not take it in
    /// time); return both results once both are done. Panics in either half are re-raised here.
    pub fn join<RA, RB>(&mut self, here: impl FnOnce() -> RA, there: impl FnOnce() -> RB + Send) -> (RA, RB)
    where
        RB: Send,
    {
        let mut there = Some(there);
        let mut result: Option<RB> = None;
        let mut call = || {
            let f = there.take().expect("job runs once");
            result = Some(f());
        };
        let ptr: *mut (dyn FnMut() + Send + '_) = &mut call;
        // SAFETY: the lifetime is erased only for the hand-over; `Waiter` below does not let this
        // function return (or unwind) before the job has finished running, so `call` outlives it.
        let ptr: Job = unsafe { core::mem::transmute::<*mut (dyn FnMut() + Send + '_), Job>(ptr) };
        // SAFETY: state is IDLE, so no other thread touches `job` (protocol on `Shared`).
        unsafe { *self.shared.job.get() = Some(ptr) };
        self.shared.state.store(POSTED, Ordering::SeqCst);
        if self.shared.sleeping.load(Ordering::SeqCst)
            && let Some(h) = &self.handle
        {
            h.thread().unpark();
        }
        let waiter = Waiter { shared: &self.shared };
        let here_result = catch_unwind(AssertUnwindSafe(here));
        waiter.finish();
        // SAFETY: the job is done (DONE observed or run here), so `panic` is ours to read.
        let worker_panic = unsafe { (*self.shared.panic.get()).take() };
        self.shared.state.store(IDLE, Ordering::Release);
        match (here_result, worker_panic) {
            (Err(p), _) | (Ok(_), Some(p)) => resume_unwind(p),
            (Ok(a), None) => (a, result.expect("job ran")),
        }
    }
}

/// Makes sure a posted job has finished before `join` returns, including when unwinding.
struct Waiter<'a> {
    shared: &'a Shared,
}

impl Waiter<'_> {
    fn finish(self) {
        self.wait();
        core::mem::forget(self);
    }

    fn wait(&self) {
        let s = self.shared;
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            spins += 1;
            if spins.is_multiple_of(64) {
                std::thread::yield_now();
            }
            match s.state.load(Ordering::Acquire) {
                DONE => return,
                POSTED => {
                    let asleep = s.sleeping.load(Ordering::SeqCst);
                    if (asleep || start.elapsed() > CALLER_PATIENCE)
                        && s.state.compare_exchange(POSTED, RUNNING, Ordering::AcqRel, Ordering::Acquire).is_ok()
                    {
                        run_job(s);
                        return;
                    }
                }
                _ => {}
            }
            core::hint::spin_loop();
        }
    }
}

impl Drop for Waiter<'_> {
    fn drop(&mut self) {
        self.wait();
    }
}

fn run_job(s: &Shared) {
    // SAFETY: we won POSTED→RUNNING, so the job pointer is ours and `call` is alive (see `join`).
    let job = unsafe { (*s.job.get()).take().expect("posted job") };
    // SAFETY: the pointee is the `call` closure on the joining thread's stack, alive until DONE.
    let r = catch_unwind(AssertUnwindSafe(|| unsafe { (*job)() }));
    if let Err(p) = r {
        // SAFETY: only the job runner writes `panic`, before DONE.
        unsafe { *s.panic.get() = Some(p) };
    }
    s.state.store(DONE, Ordering::Release);
}

fn worker(s: &Shared) {
    FlushDenormals::set_for_this_thread();
    loop {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            match s.state.load(Ordering::Acquire) {
                POSTED => break,
                EXIT => return,
                _ => {}
            }
            spins += 1;
            if spins.is_multiple_of(64) {
                // If this thread shares a core with the caller (the machine is oversubscribed),
                // spinning only steals its time: let it run.
                std::thread::yield_now();
            }
            if spins.is_multiple_of(64) && start.elapsed() > WORKER_SPIN {
                s.sleeping.store(true, Ordering::SeqCst);
                let st = s.state.load(Ordering::SeqCst);
                if st != POSTED && st != EXIT {
                    std::thread::park();
                }
                s.sleeping.store(false, Ordering::SeqCst);
                break;
            }
            core::hint::spin_loop();
        }
        if s.state.compare_exchange(POSTED, RUNNING, Ordering::AcqRel, Ordering::Acquire).is_ok() {
            run_job(s);
        }
    }
}

impl Drop for Partner {
    fn drop(&mut self) {
        self.shared.state.store(EXIT, Ordering::SeqCst);
        if let Some(h) = self.handle.take() {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// `join` on a partner if there is one, else both halves in turn on this thread.
pub fn join<RA, RB>(
    partner: Option<&mut Partner>,
    here: impl FnOnce() -> RA,
    there: impl FnOnce() -> RB + Send,
) -> (RA, RB)
where
    RB: Send,
{
    match partner {
        Some(p) => p.join(here, there),
        None => {
            let a = here();
            (a, there())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn joins_borrow_and_return() {
        let mut p = Partner::new().unwrap();
        let mut a = vec![1u64; 1000];
        let mut b = vec![2u64; 1000];
        for round in 0..2000u64 {
            let (x, y) = p.join(
                || {
                    a.iter_mut().for_each(|v| *v += round);
                    a[0]
                },
                || {
                    b.iter_mut().for_each(|v| *v += 2 * round);
                    b[999]
                },
            );
            assert_eq!(x, a[0]);
            assert_eq!(y, b[999]);
            if round % 500 == 0 {
                // let the worker fall asleep: the next job must still run (here or there)
                std::thread::sleep(Duration::from_millis(2));
            }
        }
        let total: u64 = (0..2000).sum();
        assert!(a.iter().all(|&v| v == 1 + total));
        assert!(b.iter().all(|&v| v == 2 + 2 * total));
    }

    #[test]
    fn worker_panic_is_reraised() {
        let mut p = Partner::new().unwrap();
        let r = catch_unwind(AssertUnwindSafe(|| p.join(|| 1, || panic!("boom"))));
        assert!(r.is_err());
        assert_eq!(p.join(|| 3, || 4), (3, 4), "partner still works after a panic");
    }
}
