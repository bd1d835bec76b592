//! Independent jobs spread over the machine's cores, their results in the jobs' order, so that
//! what a caller makes of them does not depend on how many threads ran or which finished first.
//! The threads are rayon's, started once: the simulation asks for its robots' SLAM to run in
//! parallel at every step, and starting a thread per step (37 µs on this project's 2-core
//! machine) cost classroom-three 46 ms of its 0.9 s.
//!
//! `MRMAP_THREADS=N` caps the threads (1: everything on the calling thread), for benchmarks that
//! compare with a serial baseline.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How many threads jobs may use: `MRMAP_THREADS` if set to a positive number, else the cores.
/// Read once: the simulation asks at every step.
pub fn threads() -> usize {
    static THREADS: std::sync::OnceLock<usize> = std::sync::OnceLock::new();
    *THREADS.get_or_init(|| {
        let n = std::env::var("MRMAP_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
        // The calling thread works too: the pool holds the others. Building fails only when
        // the pool exists already (built by a caller of rayon's own), whose size then stands;
        // `threads()` still bounds how many jobs run at once here.
        let _ = rayon::ThreadPoolBuilder::new()
            .num_threads(n.saturating_sub(1).max(1))
            .build_global();
        n
    })
}

thread_local! {
    /// Whether this thread, not one of the pool's, is working through the jobs of a [`map`] or
    /// a [`join`].
    static OUTSIDE_THE_POOL_AT_WORK: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether jobs asked for here should run here, one after the other: on a thread outside the
/// pool that is already working through jobs (a pair's searches inside a map over pairs). A job
/// it handed to the pool could only start once the pool's threads finished the outer map's
/// every other job, since this thread does not take the pool's work, and it would wait for that
/// (the first of 83 pairs once took 10 s so, against 0.35 s alone). The pool's own threads hand
/// nested jobs on: a thread that waits for them runs them itself.
fn nested_outside_the_pool() -> bool {
    rayon::current_thread_index().is_none() && OUTSIDE_THE_POOL_AT_WORK.with(|busy| busy.get())
}

/// `f()` with this thread marked as at work on jobs (see [`nested_outside_the_pool`]).
fn at_work<R>(f: impl FnOnce() -> R) -> R {
    let before = OUTSIDE_THE_POOL_AT_WORK.with(|busy| busy.replace(true));
    let r = f();
    OUTSIDE_THE_POOL_AT_WORK.with(|busy| busy.set(before));
    r
}

/// `f` of every item, in the items' order. Jobs are handed out one at a time (they may differ
/// in cost by orders of magnitude: a global search against a re-estimation).
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let workers = threads().min(items.len());
    if workers <= 1 || nested_outside_the_pool() {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let done: Mutex<Vec<(usize, R)>> = Mutex::new(Vec::with_capacity(items.len()));
    let work = || {
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(item) = items.get(i) else {
                break;
            };
            let r = f(item);
            done.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
        }
    };
    rayon::in_place_scope(|scope| {
        for _ in 1..workers {
            scope.spawn(|_| work());
        }
        at_work(work);
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}

/// [`map`] with the items started costliest first (by `cost`, ties in the items' order), the
/// results still in the items' order: a round of a few long jobs among many short ones then ends
/// with the short ones filling the threads, not with one long job running alone.
pub fn map_costliest_first<T: Sync, R: Send, C: Ord>(
    items: &[T],
    cost: impl Fn(&T) -> C,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let mut order: Vec<usize> = (0..items.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(cost(&items[i])));
    let results = map(&order, |&i| f(&items[i]));
    let mut placed: Vec<Option<R>> = std::iter::repeat_with(|| None).take(items.len()).collect();
    for (i, r) in order.into_iter().zip(results) {
        placed[i] = Some(r);
    }
    placed
        .into_iter()
        .map(|r| r.expect("every item ran once"))
        .collect()
}

/// `f` on every item, the items split into one contiguous share per thread (for many cheap jobs
/// of like cost: a thread per job would cost more than the job).
pub fn for_each_mut<T: Send>(items: &mut [T], f: impl Fn(&mut T) + Sync) {
    let workers = threads().min(items.len());
    if workers <= 1 || nested_outside_the_pool() {
        items.iter_mut().for_each(f);
        return;
    }
    let share = items.len().div_ceil(workers);
    rayon::in_place_scope(|scope| {
        let mut shares = items.chunks_mut(share);
        let mine = shares.next();
        for other in shares {
            let f = &f;
            scope.spawn(move |_| other.iter_mut().for_each(f));
        }
        if let Some(mine) = mine {
            at_work(|| mine.iter_mut().for_each(&f));
        }
    });
}

/// `a()` and `b()`, `b` on another thread when there is one (what each returns does not depend
/// on it): for the few unlike jobs of one step, such as preparing both maps of a pair.
pub fn join<A: Send, B: Send>(
    a: impl FnOnce() -> A + Send,
    b: impl FnOnce() -> B + Send,
) -> (A, B) {
    if threads() <= 1 || nested_outside_the_pool() {
        return (a(), b());
    }
    let mut from_b = None;
    let from_a = rayon::in_place_scope(|scope| {
        scope.spawn(|_| from_b = Some(b()));
        at_work(a)
    });
    (from_a, from_b.expect("the scope ends after its jobs"))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A job whose cost falls with `i`: early items finish last.
    fn churn(i: u64) -> (u64, u64) {
        let mut x = i;
        for _ in 0..(40 - i) * 20_000 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1);
        }
        (i, x)
    }

    #[test]
    fn results_come_back_in_the_items_order_whatever_their_cost() {
        let items: Vec<u64> = (0..40).collect();
        let out = map(&items, |&i| churn(i));
        let serial: Vec<(u64, u64)> = items.iter().map(|&i| churn(i)).collect();
        assert_eq!(out, serial);
    }

    #[test]
    fn every_item_is_visited_once() {
        let mut items: Vec<(u64, u64)> = (0..7).map(|i| (i, 0)).collect();
        for_each_mut(&mut items, |item| item.1 = churn(item.0 + 30).1);
        for (i, x) in items {
            assert_eq!(x, churn(i + 30).1);
        }
    }

    #[test]
    fn a_join_returns_each_side_its_own_result_even_nested() {
        let (left, (middle, right)) = join(|| churn(3), || join(|| churn(5), || churn(7)));
        assert_eq!((left, middle, right), (churn(3), churn(5), churn(7)));
    }

    #[test]
    fn no_items_no_threads() {
        let out: Vec<u8> = map(&[] as &[u8], |&x| x);
        assert!(out.is_empty());
    }

    #[test]
    fn costliest_first_keeps_the_items_order() {
        let items: Vec<u64> = (0..37).map(|i| (i * 7919) % 23).collect();
        let got = map_costliest_first(&items, |&x| x, |&x| x * 3 + 1);
        let want: Vec<u64> = items.iter().map(|&x| x * 3 + 1).collect();
        assert_eq!(got, want);
    }
}
