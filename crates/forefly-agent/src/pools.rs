//! The threads of a closed-loop step and of a training step: rayon pools
//! that share the machine's cores out between the parts of a batch, built
//! once per process, and parts run on a scoped thread each.

use std::sync::{Arc, Mutex, PoisonError};

use crate::error::{AgentError, Result};

/// `parts` rayon pools, the machine's cores shared out between them (at
/// least one thread each), for work split into parts on scoped threads.
/// burn's CPU kernels split their work on the current rayon pool: with the
/// one global pool the parts' kernels queue on the same threads, and on two
/// cores four threads (two parts, two pool workers) contend for them,
/// spinning and switching; with a pool of its own, each part runs its
/// kernels on its own cores. The training replicas and the closed-loop
/// forward run their parts on these. Built once per count of parts and kept
/// for the process (a training step used to build and tear down its pools,
/// so each step's kernels ran on new threads with empty allocator caches).
pub fn thread_pools(parts: usize) -> Result<Arc<[rayon::ThreadPool]>> {
    static POOLS: Mutex<Vec<(usize, Arc<[rayon::ThreadPool]>)>> = Mutex::new(Vec::new());
    let parts = parts.max(1);
    let mut built = POOLS.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some((_, pools)) = built.iter().find(|(n, _)| *n == parts) {
        return Ok(Arc::clone(pools));
    }
    let cores = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let threads = (cores / parts).max(1);
    let pools: Arc<[rayon::ThreadPool]> = (0..parts)
        .map(|_| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| AgentError::ThreadPool {
                    reason: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>>>()?
        .into();
    built.push((parts, Arc::clone(&pools)));
    Ok(pools)
}

/// Runs `f(part)` for every part on a scoped thread of its own and returns
/// the results in part order, or the first error; every thread is joined
/// (a part's panic is [`AgentError::WorkerPanicked`] naming `what`, turned
/// into the caller's error type `E`).
pub fn scoped_parts<P, T, E>(
    parts: impl IntoIterator<Item = P>,
    what: &'static str,
    f: impl Fn(P) -> std::result::Result<T, E> + Sync,
) -> std::result::Result<Vec<T>, E>
where
    P: Send,
    T: Send,
    E: From<AgentError> + Send,
{
    let results: Vec<std::result::Result<T, E>> = std::thread::scope(|scope| {
        let f = &f;
        let handles: Vec<_> = parts
            .into_iter()
            .map(|p| scope.spawn(move || f(p)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join()
                    .unwrap_or_else(|_| Err(E::from(AgentError::WorkerPanicked { what })))
            })
            .collect()
    });
    results.into_iter().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scoped_parts_keep_part_order_and_join_every_thread() {
        let mut data: Vec<u32> = (0..10).collect();
        let sums = scoped_parts(data.chunks_mut(3), "test", |part| {
            part.iter_mut().for_each(|x| *x *= 2);
            Ok::<_, AgentError>(part.iter().sum::<u32>())
        })
        .expect("no error");
        assert_eq!(sums, vec![6, 24, 42, 18]);
        assert_eq!(data, (0..10).map(|x| 2 * x).collect::<Vec<_>>());
        // A panic in one part and an error in another: every thread is
        // joined, the first part's failure in part order comes back.
        let out = scoped_parts(0..4u32, "a test part", |k| match k {
            1 => panic!("part 1"),
            3 => Err(AgentError::ThreadPool {
                reason: "test".to_owned(),
            }),
            _ => Ok(k),
        });
        assert!(matches!(
            out,
            Err(AgentError::WorkerPanicked {
                what: "a test part"
            })
        ));
    }

    #[test]
    fn pools_are_built_once_per_count() {
        let a = thread_pools(2).expect("pools");
        let b = thread_pools(2).expect("pools");
        assert_eq!(a.len(), 2);
        assert!(Arc::ptr_eq(&a, &b));
    }
}
