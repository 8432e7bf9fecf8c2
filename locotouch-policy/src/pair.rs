//! Two threads through one batch-1 forward pass, each streaming half of every large weight.
//!
//! A control step at batch 1 (the student's GRU and MLPs) is a chain of matrix-vector
//! products that each stream a weight of up to 3 MB for little arithmetic. Two cores, each
//! streaming half of every weight, finish it sooner, but only if the hand-off costs less than
//! the half it saves: rayon's `join` wakes a parked worker (tens of microseconds here, more
//! than the whole product). So a runtime with two threads keeps a helper thread of its own
//! that runs the same forward pass on the same inputs in step with it (a team of two). At
//! each large product ([`gemm`](crate::tensor::gemm) of at most
//! [`FEW_ROWS`](crate::tensor::FEW_ROWS) rows) each member computes one half of the output
//! columns and the two trade halves through a double-buffered slot. The small work between
//! products (convolutions, gates, activations) runs on both members alike.
//!
//! Nothing is shared but copies: the helper owns a copy of the network and receives each
//! step's inputs. The halves are the same whatever computes them (a forward pass without a
//! team computes both halves one after the other), so the results are the same bits on one
//! thread or two.

use std::cell::RefCell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// How long an idle helper spins for the next step before it parks.
const SPIN: Duration = Duration::from_micros(300);

/// The slots through which the two members trade their halves of each product.
#[derive(Debug, Default)]
struct Exchange {
    /// `[rank][generation % 2]`: a member's half of its latest products (double-buffered: a
    /// member writes product g + 1's half only after the partner has published g, which it
    /// does after reading the member's half of g - 1 from the same slot).
    halves: [[Mutex<Vec<f32>>; 2]; 2],
    /// The number of products each member has published (written by that member alone: it is
    /// also the member's own count of the products it has traded).
    published: [AtomicU64; 2],
    /// Set when a member's pass ended early (a panic): the partner stops waiting.
    broken: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

/// One member's view of its team (installed on its thread for the duration of a pass).
#[derive(Debug)]
struct Member {
    rank: usize,
    exchange: Arc<Exchange>,
}

thread_local! {
    static MEMBER: RefCell<Option<Member>> = const { RefCell::new(None) };
}

/// Runs `f` as member `rank` of the team trading through `exchange`.
fn as_member<R>(rank: usize, exchange: &Arc<Exchange>, f: impl FnOnce() -> R) -> R {
    struct Leave;
    impl Drop for Leave {
        fn drop(&mut self) {
            if let Some(member) = MEMBER.with(|m| m.borrow_mut().take())
                && std::thread::panicking()
            {
                member.exchange.broken.store(true, Ordering::SeqCst);
            }
        }
    }
    MEMBER.with(|m| {
        *m.borrow_mut() = Some(Member {
            rank,
            exchange: exchange.clone(),
        })
    });
    let _leave = Leave;
    f()
}

/// The rank of this thread's team membership, if a pass is running in a team.
pub(crate) fn rank() -> Option<usize> {
    MEMBER.with(|m| m.borrow().as_ref().map(|m| m.rank))
}

/// Trades halves of a product `c` (`m x n`, row-major) split at column `half`: this member
/// has computed its half (rank 0 the columns before `half`, rank 1 the others), publishes it
/// and copies the partner's half into `c`.
///
/// # Panics
/// When the partner's pass has ended early (it panicked): the product cannot be completed.
pub(crate) fn trade(c: &mut [f32], m: usize, n: usize, half: usize) {
    MEMBER.with(|cell| {
        let guard = cell.borrow();
        let Some(member) = guard.as_ref() else {
            return;
        };
        let (rank, other) = (member.rank, 1 - member.rank);
        let ex = &*member.exchange;
        // This product's number (from 1; the slot alternates with it).
        let generation = ex.published[rank].load(Ordering::Relaxed) + 1;
        let slot = (generation % 2) as usize;
        let columns = |r: usize| if r == 0 { 0..half } else { half..n };
        {
            let mut mine = lock(&ex.halves[rank][slot]);
            mine.clear();
            for row in c.chunks_exact(n).take(m) {
                mine.extend_from_slice(&row[columns(rank)]);
            }
        }
        ex.published[rank].store(generation, Ordering::Release);
        let mut spins = 0u32;
        while ex.published[other].load(Ordering::Acquire) < generation {
            if ex.broken.load(Ordering::SeqCst) {
                panic!("the batch-1 helper thread's pass ended early");
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(1024) {
                std::thread::yield_now();
            } else {
                std::hint::spin_loop();
            }
        }
        let theirs = lock(&ex.halves[other][slot]);
        let width = columns(other).len();
        for (row, src) in c
            .chunks_exact_mut(n)
            .take(m)
            .zip(theirs.chunks_exact(width))
        {
            row[columns(other)].copy_from_slice(src);
        }
    })
}

/// What the owner hands the helper for one pass.
#[derive(Debug, Default)]
struct Posted<T> {
    /// The latest pass's input, filled in place by the owner; the helper swaps it with its
    /// own (the previous pass's buffers come back to be filled: no allocation per pass).
    input: T,
    stop: bool,
}

#[derive(Debug)]
struct Mailbox<T> {
    posted: Mutex<Posted<T>>,
    /// Passes posted so far, raised by the owner while it holds `posted` (a helper that reads
    /// it under the lock before it waits cannot miss a pass; it spins on it without the lock).
    count: AtomicU64,
    parked: AtomicBool,
    wake: Condvar,
}

/// A helper thread that runs `pass` on each input the owner posts, as rank 1 of the owner's
/// team, while the owner runs the same pass as rank 0 ([`Team::run`]).
#[derive(Debug)]
pub(crate) struct Team<T: Default + Send + 'static> {
    exchange: Arc<Exchange>,
    mailbox: Arc<Mailbox<T>>,
    thread: Option<JoinHandle<()>>,
}

impl<T: Default + Send + 'static> Team<T> {
    /// Starts the helper; `pass` is its half of each pass (its own copy of the network).
    pub(crate) fn spawn(
        name: &str,
        mut pass: impl FnMut(&mut T) + Send + 'static,
    ) -> std::io::Result<Self> {
        let exchange = Arc::new(Exchange::default());
        let mailbox = Arc::new(Mailbox {
            posted: Mutex::new(Posted::default()),
            count: AtomicU64::new(0),
            parked: AtomicBool::new(false),
            wake: Condvar::new(),
        });
        let (ex, mb) = (exchange.clone(), mailbox.clone());
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || {
                let mut seen = 0u64;
                let mut input = T::default();
                loop {
                    // Spin for the next pass, then park.
                    let spun = Instant::now();
                    let mut spins = 0u32;
                    while mb.count.load(Ordering::Acquire) == seen {
                        spins = spins.wrapping_add(1);
                        if spins.is_multiple_of(256) && spun.elapsed() > SPIN {
                            let mut posted = lock(&mb.posted);
                            mb.parked.store(true, Ordering::SeqCst);
                            while mb.count.load(Ordering::SeqCst) == seen && !posted.stop {
                                posted = mb.wake.wait(posted).unwrap_or_else(|e| e.into_inner());
                            }
                            mb.parked.store(false, Ordering::SeqCst);
                            break;
                        }
                        std::hint::spin_loop();
                    }
                    {
                        let mut posted = lock(&mb.posted);
                        if posted.stop {
                            return;
                        }
                        let count = mb.count.load(Ordering::SeqCst);
                        if count == seen {
                            continue;
                        }
                        seen = count;
                        std::mem::swap(&mut posted.input, &mut input);
                    }
                    let done = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        as_member(1, &ex, || pass(&mut input))
                    }));
                    // After a panic the owner sees `broken` and stops waiting; this team is
                    // finished.
                    if done.is_err() {
                        return;
                    }
                }
            })?;
        Ok(Team {
            exchange,
            mailbox,
            thread: Some(thread),
        })
    }

    /// Posts an input to the helper (`fill` writes it in place) and runs `pass` here as rank
    /// 0, the helper running its own pass on that input beside it. Once a helper's pass has
    /// failed, `pass` runs alone (the same results, on one thread).
    ///
    /// The helper's pass must make the same sequence of split products as this one (the same
    /// network on the same shapes): validate the input before posting it.
    ///
    /// # Panics
    /// When the helper's pass panics during this one (a product left half done).
    pub(crate) fn run<R>(&mut self, fill: impl FnOnce(&mut T), pass: impl FnOnce() -> R) -> R {
        if self.exchange.broken.load(Ordering::SeqCst) {
            return pass();
        }
        {
            let mut posted = lock(&self.mailbox.posted);
            fill(&mut posted.input);
            self.mailbox.count.fetch_add(1, Ordering::SeqCst);
            if self.mailbox.parked.load(Ordering::SeqCst) {
                self.mailbox.wake.notify_one();
            }
        }
        as_member(0, &self.exchange, pass)
    }
}

impl<T: Default + Send + 'static> Drop for Team<T> {
    fn drop(&mut self) {
        {
            let mut posted = lock(&self.mailbox.posted);
            posted.stop = true;
            self.mailbox.count.store(u64::MAX, Ordering::Release);
            self.mailbox.wake.notify_one();
        }
        // The helper's pass may wait for a trade this side never makes (a pass that failed
        // here): mark the team broken so that it gives up.
        self.exchange.broken.store(true, Ordering::SeqCst);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A pass of `products` split products of `[1, n]` in which every column j of product p
    /// is `p * 1000 + j + input`.
    fn pass(products: usize, n: usize, input: f32) -> Vec<f32> {
        let mut all = Vec::new();
        for p in 0..products {
            let mut c = vec![0.0f32; n];
            let half = (n / 2).next_multiple_of(16);
            let columns = match rank() {
                None => 0..n,
                Some(0) => 0..half,
                Some(_) => half..n,
            };
            for j in columns {
                c[j] = (p * 1000 + j) as f32 + input;
            }
            trade(&mut c, 1, n, half);
            all.extend_from_slice(&c);
        }
        all
    }

    #[test]
    fn a_team_of_two_completes_every_product_as_one_thread_does() {
        let mut team = Team::spawn("test-helper", |input: &mut f32| {
            pass(7, 100, *input);
        })
        .unwrap();
        for step in 0..300 {
            let input = step as f32 * 0.5;
            let alone = pass(7, 100, input);
            let together = team.run(|slot| *slot = input, || pass(7, 100, input));
            assert_eq!(alone, together, "step {step}");
            if step == 150 {
                // Let the helper park; the next step wakes it.
                std::thread::sleep(SPIN * 4);
            }
        }
    }

    #[test]
    fn a_helper_that_panics_breaks_the_owners_wait_instead_of_hanging_it() {
        let mut team = Team::spawn("test-helper", |_: &mut ()| panic!("in the helper")).unwrap();
        let caught = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            team.run(|_| {}, || pass(1, 64, 0.0))
        }));
        assert!(caught.is_err());
        // Then the owner's passes run alone.
        assert_eq!(team.run(|_| {}, || pass(2, 64, 1.0)), pass(2, 64, 1.0));
    }
}
