//! Work spread over threads: jobs in stripes (job `j` to worker `j %
//! threads`), each worker with its own state (a world cache, say), results
//! back in job order: the pool behind demonstration rendering and perturbed
//! flights (parts on a scoped thread each: [`forefly_agent::scoped_parts`]).

use crate::error::{Result, TrainError};

/// Runs `f(state, job)` for every job on `threads` workers (1 to 16), each
/// worker's `state` made by `init` on its own thread; returns the results
/// in job order, or the first error (a worker's panic is
/// [`TrainError::WorkerPanicked`] naming `what`).
pub(crate) fn striped_map<J, S, T>(
    jobs: &[J],
    threads: usize,
    what: &'static str,
    init: impl Fn() -> S + Sync,
    f: impl Fn(&mut S, &J) -> Result<T> + Sync,
) -> Result<Vec<T>>
where
    J: Sync,
    T: Send,
{
    let threads = threads.clamp(1, 16);
    let results: Vec<Result<Vec<(usize, T)>>> = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|w| {
                let (init, f) = (&init, &f);
                scope.spawn(move || -> Result<Vec<(usize, T)>> {
                    let mut state = init();
                    let mut done = Vec::new();
                    for (j, job) in jobs.iter().enumerate().filter(|(j, _)| j % threads == w) {
                        done.push((j, f(&mut state, job)?));
                    }
                    Ok(done)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| h.join().unwrap_or(Err(TrainError::WorkerPanicked { what })))
            .collect()
    });
    let mut out = Vec::with_capacity(jobs.len());
    for r in results {
        out.extend(r?);
    }
    out.sort_by_key(|(j, _)| *j);
    Ok(out.into_iter().map(|(_, t)| t).collect())
}

/// [`striped_map`] on two workers, each running its jobs inside a rayon pool
/// of its own (half the cores: burn's CPU kernels split their work on the
/// current pool), for jobs of the network (encoding frames): a job's result
/// does not depend on which worker ran it.
pub(crate) fn striped_on_pools<J, T>(
    jobs: &[J],
    what: &'static str,
    f: impl Fn(&J) -> Result<T> + Sync,
) -> Result<Vec<T>>
where
    J: Sync,
    T: Send,
{
    let pools = forefly_agent::thread_pools(2)?;
    let next = std::sync::atomic::AtomicUsize::new(0);
    striped_map(
        jobs,
        pools.len(),
        what,
        || &pools[next.fetch_add(1, std::sync::atomic::Ordering::Relaxed) % pools.len()],
        |pool, job| pool.install(|| f(job)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_come_back_in_job_order_with_per_worker_state() {
        let jobs: Vec<usize> = (0..23).collect();
        for threads in [1, 2, 5, 40] {
            let out = striped_map(
                &jobs,
                threads,
                "test",
                || 0usize,
                |seen, &j| {
                    *seen += 1;
                    Ok((j * j, *seen))
                },
            )
            .expect("no error");
            assert_eq!(
                out.iter().map(|(sq, _)| *sq).collect::<Vec<_>>(),
                jobs.iter().map(|j| j * j).collect::<Vec<_>>()
            );
            // Each worker counts its own jobs: worker 0's k-th job sees k.
            assert_eq!(out[0].1, 1);
            assert_eq!(
                out[threads.clamp(1, 16).min(22)].1,
                if threads.clamp(1, 16) < 23 { 2 } else { 1 }
            );
        }
        let err = striped_map(
            &jobs,
            2,
            "test",
            || (),
            |(), &j| {
                if j == 7 {
                    Err(TrainError::EmptyTrainSet)
                } else {
                    Ok(j)
                }
            },
        );
        assert!(matches!(err, Err(TrainError::EmptyTrainSet)));
    }
}
