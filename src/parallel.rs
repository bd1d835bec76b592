//! Independent jobs spread over the machine's cores, their results in the jobs' order, so that
//! what a caller makes of them does not depend on how many threads ran or which finished first.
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
        std::env::var("MRMAP_THREADS")
            .ok()
            .and_then(|v| v.trim().parse::<usize>().ok())
            .filter(|&n| n > 0)
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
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
    std::thread::scope(|scope| {
        for _ in 0..workers {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else {
                        break;
                    };
                    let r = f(item);
                    done.lock().unwrap_or_else(|e| e.into_inner()).push((i, r));
                }
            });
        }
    });
    let mut done = done.into_inner().unwrap_or_else(|e| e.into_inner());
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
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
    std::thread::scope(|scope| {
        let mut shares = items.chunks_mut(share);
        let mine = shares.next();
        for other in shares {
            let f = &f;
            scope.spawn(move || other.iter_mut().for_each(f));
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
}
