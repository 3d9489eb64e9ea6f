//! The GMM's E- and M-steps, and the prior's evaluation, split their work over the current rayon
//! pool: the results are bit for bit the same for any number of threads.

use dynfit::{fit_with_prior, ClusterInit, DynamicsPriorGmm, EmStop, FitParams, GmmPriorParams};

use crate::common::{flat_cov, flat_fm, flat_fv, rng, System};

/// Every number a prior update and the fit on it produce, as bits.
fn run(threads: usize) -> Vec<u64> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("thread pool");
    pool.install(|| {
        let mut r = rng(41);
        // 2·dX + dU = 18 gives E-step blocks of 256 rows (of at most 8192 / 18), so the
        // 30 × 31 = 930 points of the window make 4 blocks: a split for 2 and 3 threads.
        let (dx, du, t_len) = (7, 4, 32);
        let sys = System::random(&mut r, t_len, dx, du);
        let mut params = GmmPriorParams {
            max_clusters: 5,
            ..GmmPriorParams::default()
        };
        params.em.stop = EmStop::Never;
        params.em.max_iterations = 8;
        let mut prior = DynamicsPriorGmm::new(params).expect("params");
        let mut bits = Vec::new();
        for (i, n) in [(1, 20), (2, 10)] {
            let batch = sys.rollout(&mut r, n, 0.05);
            let info = prior
                .update(&batch, &ClusterInit::Seeded(i))
                .expect("update");
            bits.extend(info.log_likelihoods.iter().map(|l| l.to_bits()));
            let fit = fit_with_prior(&batch, &prior, &FitParams::default()).expect("fit");
            for v in [flat_fm(&fit), flat_fv(&fit), flat_cov(&fit)] {
                bits.extend(v.iter().map(|x| x.to_bits()));
            }
        }
        bits
    })
}

#[test]
fn prior_update_and_fit_do_not_depend_on_the_thread_count() {
    let one = run(1);
    for threads in [2, 3] {
        let many = run(threads);
        assert_eq!(one.len(), many.len(), "{threads} threads");
        let first = one.iter().zip(&many).position(|(a, b)| a != b);
        assert_eq!(
            first, None,
            "{threads} threads differ from 1 at number {first:?}"
        );
    }
}
