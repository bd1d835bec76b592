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

/// `f` of every item, in the items' order. Jobs are handed out one at a time (they may differ
/// in cost by orders of magnitude: a global search against a re-estimation).
pub fn map<T: Sync, R: Send>(items: &[T], f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let workers = threads().min(items.len());
    if workers <= 1 {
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
        work();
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
    if workers <= 1 {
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
            mine.iter_mut().for_each(&f);
        }
    });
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
