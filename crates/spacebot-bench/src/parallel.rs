//! Independent jobs (episodes, oracle verdicts) side by side on scoped threads.
//!
//! Each worker owns everything it mutates (a policy copy, a simulator, an oracle), and every job is a
//! pure function of its index and the worker's state after a reset, so the results do not depend on
//! how many workers run or which one takes which job.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The threads an evaluation uses by default: one per available core.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// Runs `job(worker, i)` for every `i < count`, one thread per worker, each taking the next index when
/// it finishes the last; returns the results in index order. With one worker it runs on the calling
/// thread. The first error stops every worker at its next job and is returned.
///
/// # Panics
/// If `workers` is empty while `count > 0` (a caller's bug: no one could run the jobs).
///
/// # Errors
/// The first error a job returns.
pub fn map_indexed<W, T, E>(
    workers: &mut [W],
    count: usize,
    job: impl Fn(&mut W, usize) -> Result<T, E> + Sync,
) -> Result<Vec<T>, E>
where
    W: Send,
    T: Send,
    E: Send,
{
    if count == 0 {
        return Ok(Vec::new());
    }
    assert!(!workers.is_empty(), "map_indexed needs at least one worker for {count} jobs");
    if workers.len() == 1 || count == 1 {
        let worker = &mut workers[0];
        return (0..count).map(|i| job(worker, i)).collect();
    }
    let next = AtomicUsize::new(0);
    let failed = AtomicBool::new(false);
    let first_error: Mutex<Option<(usize, E)>> = Mutex::new(None);
    let mut slots: Vec<Option<T>> = (0..count).map(|_| None).collect();
    let done: Vec<Vec<(usize, T)>> = std::thread::scope(|scope| {
        let handles: Vec<_> = workers
            .iter_mut()
            .map(|worker| {
                let (next, failed, first_error, job) = (&next, &failed, &first_error, &job);
                scope.spawn(move || {
                    let mut out = Vec::new();
                    while !failed.load(Ordering::Relaxed) {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= count {
                            break;
                        }
                        match job(worker, i) {
                            Ok(t) => out.push((i, t)),
                            Err(e) => {
                                failed.store(true, Ordering::Relaxed);
                                let mut slot = first_error.lock().unwrap_or_else(|p| p.into_inner());
                                // Keep the error of the lowest index, as a sequential run would report.
                                if slot.as_ref().is_none_or(|(j, _)| i < *j) {
                                    *slot = Some((i, e));
                                }
                                break;
                            }
                        }
                    }
                    out
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap_or_else(|panic| std::panic::resume_unwind(panic))).collect()
    });
    if let Some((_, e)) = first_error.into_inner().unwrap_or_else(|p| p.into_inner()) {
        return Err(e);
    }
    for (i, t) in done.into_iter().flatten() {
        slots[i] = Some(t);
    }
    Ok(slots.into_iter().map(|t| t.expect("every index below count is taken exactly once")).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_index_order_whatever_the_worker_count() {
        for workers in [1, 2, 3, 8] {
            let mut w: Vec<usize> = vec![0; workers];
            let out = map_indexed(&mut w, 100, |calls, i| {
                *calls += 1;
                Ok::<_, ()>(i * i)
            })
            .unwrap();
            assert_eq!(out, (0..100).map(|i| i * i).collect::<Vec<_>>());
            assert_eq!(w.iter().sum::<usize>(), 100, "each job runs once");
        }
    }

    #[test]
    fn an_error_stops_the_run_and_is_returned() {
        let mut w = vec![(); 2];
        let out = map_indexed(&mut w, 1000, |_, i| if i == 17 { Err(i) } else { Ok(i) });
        assert_eq!(out, Err(17));
        assert_eq!(map_indexed(&mut Vec::<()>::new(), 0, |_, i| Ok::<_, ()>(i)), Ok(vec![]));
    }
}
