//! Tests of the spinning team: every job runs once, helpers sleep and wake, panics reach the caller.

use super::*;
use std::sync::atomic::AtomicU32;

/// Runs `n` jobs that each add their index into `slots`; returns the slots.
fn batch(team: &Team, n: usize) -> Vec<u32> {
    let slots: Vec<AtomicU32> = (0..n).map(|_| AtomicU32::new(0)).collect();
    let jobs: Vec<Job> = slots
        .iter()
        .enumerate()
        .map(|(k, s)| {
            Box::new(move || {
                s.fetch_add(k as u32 + 1, Ordering::Relaxed);
            }) as Job
        })
        .collect();
    team.run(jobs);
    slots.into_iter().map(AtomicU32::into_inner).collect()
}

#[test]
fn every_job_of_every_batch_runs_exactly_once() {
    let team = Team::new(3);
    assert_eq!(team.threads(), 3);
    for round in 0..20_000 {
        let n = 1 + round % 9;
        let got = batch(&team, n);
        let want: Vec<u32> = (1..=n as u32).collect();
        assert_eq!(got, want, "round {round}");
    }
}

#[test]
fn a_batch_larger_than_the_slots_runs_every_job_once() {
    let team = Team::new(3);
    for n in [MAX_JOBS, MAX_JOBS + 1, 2 * MAX_JOBS + 5] {
        let want: Vec<u32> = (1..=n as u32).collect();
        assert_eq!(batch(&team, n), want, "{n} jobs");
    }
}

#[test]
fn a_team_larger_than_the_machine_runs_every_job_once() {
    // More threads than this machine has cores, and batch after batch: a helper still
    // scanning one batch meets the next one's jobs as they open, and must count them as
    // the caller does. A miscount would leave the caller waiting for ever, so the rounds
    // run on their own thread and the test waits for them with a deadline.
    let (done, finished) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let team = Team::new(8);
        for round in 0..100_000 {
            let n = 2 + round % 39;
            let want: Vec<u32> = (1..=n as u32).collect();
            if batch(&team, n) != want {
                let _ = done.send(Err(format!("round {round}: a job ran twice or never")));
                return;
            }
        }
        let _ = done.send(Ok(()));
    });
    match finished.recv_timeout(Duration::from_secs(60)) {
        Ok(result) => result.unwrap(),
        Err(_) => panic!("a batch never finished: its jobs were miscounted"),
    }
}

#[test]
fn sleeping_helpers_wake_for_a_batch_that_needs_two_threads() {
    let team = Team::new(2);
    for _ in 0..3 {
        // Long enough for the helper to stop spinning and sleep.
        std::thread::sleep(SPIN * 20);
        let (a, b) = (AtomicBool::new(false), AtomicBool::new(false));
        let met = AtomicUsize::new(0);
        // Each job waits for the other to start: only two threads at once finish both.
        let meet = |mine: &AtomicBool, other: &AtomicBool| {
            mine.store(true, Ordering::SeqCst);
            let t = Instant::now();
            while !other.load(Ordering::SeqCst) && t.elapsed() < Duration::from_secs(10) {
                std::hint::spin_loop();
            }
            if other.load(Ordering::SeqCst) {
                met.fetch_add(1, Ordering::SeqCst);
            }
        };
        team.run(vec![Box::new(|| meet(&a, &b)), Box::new(|| meet(&b, &a))]);
        assert_eq!(met.load(Ordering::SeqCst), 2, "the helper never joined in");
    }
}

/// Waits up to `limit` for `want` helpers to sleep; returns how many do.
fn sleepers_within(team: &Team, want: usize, limit: Duration) -> usize {
    let t = Instant::now();
    loop {
        let now = team.shared.sleepers.load(Ordering::SeqCst);
        if now == want || t.elapsed() >= limit {
            return now;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn resting_helpers_sleep_at_once_and_wake_for_the_next_batch() {
    // Helpers that would spin for a minute after each batch.
    let team = Team::spinning_for(3, Duration::from_secs(60));
    for round in 0..3 {
        assert_eq!(batch(&team, 5), vec![1, 2, 3, 4, 5]);
        // Without a rest they keep spinning (so the check below can fail).
        std::thread::sleep(Duration::from_millis(50));
        assert_eq!(
            team.shared.sleepers.load(Ordering::SeqCst),
            0,
            "round {round}"
        );
        team.rest();
        let asleep = sleepers_within(&team, 2, Duration::from_secs(10));
        assert_eq!(asleep, 2, "round {round}: resting helpers still spin");
    }
    // And both wake for a batch that needs every thread at once.
    let started = AtomicUsize::new(0);
    let all_three = || {
        started.fetch_add(1, Ordering::SeqCst);
        let t = Instant::now();
        while started.load(Ordering::SeqCst) < 3 && t.elapsed() < Duration::from_secs(10) {
            std::hint::spin_loop();
        }
        started.load(Ordering::SeqCst) >= 3
    };
    let met: Vec<AtomicBool> = (0..3).map(|_| AtomicBool::new(false)).collect();
    let jobs: Vec<Job> = met
        .iter()
        .map(|m| Box::new(move || m.store(all_three(), Ordering::SeqCst)) as Job)
        .collect();
    team.run(jobs);
    assert!(
        met.iter().all(|m| m.load(Ordering::SeqCst)),
        "a rested helper never woke"
    );
}

#[test]
fn a_panic_in_a_job_reaches_the_caller_and_the_team_goes_on() {
    let team = Team::new(2);
    for _ in 0..50 {
        let done = AtomicUsize::new(0);
        let result = catch_unwind(AssertUnwindSafe(|| {
            let mut jobs: Vec<Job> = (0..7)
                .map(|_| {
                    Box::new(|| {
                        done.fetch_add(1, Ordering::SeqCst);
                    }) as Job
                })
                .collect();
            jobs.insert(3, Box::new(|| panic!("job failed")));
            team.run(jobs);
        }));
        let payload = result.expect_err("the panic was swallowed");
        assert_eq!(payload.downcast_ref::<&str>(), Some(&"job failed"));
        // The other jobs still ran, and none is left over for the next batch.
        assert_eq!(done.load(Ordering::SeqCst), 7);
        assert_eq!(batch(&team, 4), vec![1, 2, 3, 4]);
    }
}

#[test]
fn a_team_of_one_runs_on_the_caller() {
    let team = Team::new(1);
    assert_eq!(team.threads(), 1);
    let caller = std::thread::current().id();
    let ran_on = Mutex::new(Vec::new());
    let jobs: Vec<Job> = (0..4)
        .map(|_| Box::new(|| lock(&ran_on).push(std::thread::current().id())) as Job)
        .collect();
    team.run(jobs);
    assert_eq!(*lock(&ran_on), vec![caller; 4]);
}
