//! What a run does: a timeline of controller commands (and, on the simulator, pushes).
//!
//! The timeline counts from the moment the controller is tared and ready; the scenario a
//! configuration asks for, checked against the arm, is built in `from_config`.

mod from_config;

pub(crate) use from_config::{configured, mode_label};

use kraken_control::trajectory::{Bell, Fourier, Trajectory};
use kraken_control::{Command, Mode, Phase};
use kraken_dynamics::Vec3;
use kraken_telemetry::ipc::OperatorCommand;

/// One step of the timeline.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Action<const N: usize> {
    /// Send a command to the controller.
    Command(Command<N>),
    /// Answer an operator command as one from `host-cli` would be (the same checks and
    /// composition: a parameter change on one axis, a set-point timed by the joints).
    Operator(OperatorCommand),
    /// Push the simulated arm with this force (base frame, N) for this long (s).
    Push {
        /// Force.
        force: Vec3,
        /// Duration at full strength.
        hold_s: f64,
        /// Where: the link (0-based) and the point in its frame; `None`, the tool.
        on: Option<(usize, Vec3)>,
    },
    /// The run is over.
    End,
}

/// A timeline: `(seconds after ready, action)`, in order.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Scenario<const N: usize> {
    steps: Vec<(f64, Action<N>)>,
    next: usize,
    ready_at: Option<f64>,
    /// An excitation run, laid out when the arm is ready (the move to its start depends on
    /// where the arm was tared).
    excitation: Option<(Fourier<N>, f64)>,
    /// Upper bound of the run's length (s from ready), for timelines laid out late.
    bound_s: Option<f64>,
    /// A static-poses run: the poses and the rest in each, laid out when the arm is ready.
    poses: Option<(Vec<[f64; N]>, f64)>,
}

/// Rest at the start of the excitation before it begins (s).
const SETTLE_S: f64 = 1.0;
/// Time the tare may take, in the length bound of an excitation run (s).
const TARE_ALLOWANCE_S: f64 = 10.0;

/// Duration of the minimum-jerk move over `distance` rad: 2.5 s per rad, at least 2 s
/// (peak speed at most 0.75 rad/s, peak acceleration about 1.2 rad/s²).
fn move_time(distance: f64) -> f64 {
    (2.5 * distance).max(2.0)
}

/// The thesis' bell move on joint 1 (eq. 4.2, [`Bell::thesis`]) where joint 1 can make it:
/// its peak speed, `pi/2 * 8 / 3 = 4.2 rad/s`, within 80 % of `joint1_speed`. That holds for
/// the lab arm (6.3 rad/s, the FHA-8C's 60 rpm). A slower joint (the 7-joint arm's shoulder)
/// gets the same width and centre with the steepness `b` lowered until it does: the peak
/// speed of `1 / (1 + u^(2b))` is close to `b / 2` per unit of `u`.
pub(crate) fn thesis_bell<const N: usize>(joint1_speed: f64) -> Bell<N> {
    let mut bell = Bell::thesis([0.0; N]);
    while bell.b > 1 && peak_speed(&bell) > 0.8 * joint1_speed {
        bell.b -= 1;
    }
    bell
}

/// Largest `|q'|` of joint 1 along the bell (sampled every millisecond).
fn peak_speed<const N: usize>(bell: &Bell<N>) -> f64 {
    let end = 2.0 * bell.c_s;
    (0..=(end * 1000.0) as usize)
        .map(|k| (bell.amplitude[0] * bell.profile(k as f64 * 1e-3).1).abs())
        .fold(0.0, f64::max)
}

/// The first time after the centre when the bell is within 10 urad of rest, to the 0.1 s.
fn bell_at_rest_s<const N: usize>(bell: &Bell<N>) -> f64 {
    let mut t = bell.c_s;
    while t < 10.0 * bell.c_s && bell.amplitude[0] * bell.profile(t).0 > 1e-5 {
        t += 0.1;
    }
    t
}

impl<const N: usize> Scenario<N> {
    /// The default run: the thesis' bell move on joint 1 (eq. 4.2: `a = 3 s`, `b = 16`,
    /// `c = 15 s`, out by pi/2 and back), then the configured force mode, a push at the
    /// tool, its release, and a hold. `joint1_speed` is joint 1's velocity limit (rad/s).
    pub(crate) fn default_run(mode: Mode, push: Vec3, joint1_speed: f64) -> Self {
        let bell = thesis_bell::<N>(joint1_speed);
        // The bell is back at rest (within 10 urad) this long after its start.
        let rest = bell_at_rest_s(&bell);
        Self {
            steps: vec![
                (
                    0.0,
                    Action::Command(Command::Start {
                        mode: Mode::Position,
                        trajectory: Some(Trajectory::Bell(bell)),
                    }),
                ),
                (rest, Action::Command(Command::Stop)),
                (rest + 0.2, Action::Command(Command::Start { mode, trajectory: None })),
                (rest + 1.5, Action::Push { force: push, hold_s: 4.0, on: None }),
                (rest + 10.0, Action::Command(Command::Stop)),
                (rest + 10.5, Action::End),
            ],
            next: 0,
            ready_at: None,
            excitation: None,
            bound_s: None,
            poses: None,
        }
    }

    /// A timeline given step by step (`kind = "script"`), from the tare on; it ends at its
    /// `End`, if it has one.
    pub(crate) fn script(steps: Vec<(f64, Action<N>)>) -> Self {
        Self { steps, next: 0, ready_at: None, excitation: None, bound_s: None, poses: None }
    }

    /// Tare, then run `mode` until stopped.
    pub(crate) fn hold(mode: Mode) -> Self {
        Self {
            steps: vec![(0.0, Action::Command(Command::Start { mode, trajectory: None }))],
            next: 0,
            ready_at: None,
            excitation: None,
            bound_s: None,
            poses: None,
        }
    }

    /// An excitation run: tare; position mode holding, a minimum-jerk move to the
    /// trajectory's start `q(0)`; rest; `trajectory` in position mode for `duration_s`; stop
    /// (at rest where it started); end. `lower` and `upper` (the joint limits) bound the
    /// move, for the run's length.
    pub(crate) fn excitation(
        trajectory: Fourier<N>,
        duration_s: f64,
        lower: [f64; N],
        upper: [f64; N],
    ) -> Self {
        let widest = (0..N).map(|j| upper[j] - lower[j]).fold(0.0, f64::max);
        Self {
            steps: Vec::new(),
            next: 0,
            ready_at: None,
            excitation: Some((trajectory, duration_s)),
            bound_s: Some(TARE_ALLOWANCE_S + move_time(widest) + SETTLE_S + duration_s + 2.0),
            poses: None,
        }
    }

    /// A static-poses run (for `host-cli calibrate`): tare; position mode; for each pose a
    /// minimum-jerk move to it, then `hold_s` at rest there; stop; end. `lower` and `upper`
    /// (the joint limits) bound the moves, for the run's length.
    pub(crate) fn poses(poses: Vec<[f64; N]>, hold_s: f64, lower: [f64; N], upper: [f64; N]) -> Self {
        let widest = (0..N).map(|j| upper[j] - lower[j]).fold(0.0, f64::max);
        let bound = TARE_ALLOWANCE_S + poses.len() as f64 * (move_time(widest) + hold_s) + 2.0;
        Self {
            steps: Vec::new(),
            next: 0,
            ready_at: None,
            excitation: None,
            bound_s: Some(bound),
            poses: Some((poses, hold_s)),
        }
    }

    fn lay_out_poses(poses: &[[f64; N]], hold_s: f64, from: &[f64; N]) -> Vec<(f64, Action<N>)> {
        let mut steps =
            vec![(0.0, Action::Command(Command::Start { mode: Mode::Position, trajectory: None }))];
        let (mut t, mut here) = (0.0, *from);
        for q in poses {
            let distance = (0..N).map(|j| (q[j] - here[j]).abs()).fold(0.0, f64::max);
            let t_move = move_time(distance);
            steps.push((t, Action::Command(Command::MoveTo { q: *q, duration_s: t_move })));
            t += t_move + hold_s;
            here = *q;
        }
        steps.push((t, Action::Command(Command::Stop)));
        steps.push((t + 0.5, Action::End));
        steps
    }

    fn lay_out_excitation(trajectory: Fourier<N>, duration_s: f64, from: &[f64; N]) -> Vec<(f64, Action<N>)> {
        let start = trajectory.at(0.0).q;
        let distance = (0..N).map(|j| (start[j] - from[j]).abs()).fold(0.0, f64::max);
        let t_move = move_time(distance);
        let t_run = t_move + SETTLE_S;
        vec![
            (0.0, Action::Command(Command::Start { mode: Mode::Position, trajectory: None })),
            (0.0, Action::Command(Command::MoveTo { q: start, duration_s: t_move })),
            (t_run - 0.1, Action::Command(Command::Stop)),
            (
                t_run,
                Action::Command(Command::Start {
                    mode: Mode::Position,
                    trajectory: Some(Trajectory::Fourier(trajectory)),
                }),
            ),
            (t_run + duration_s, Action::Command(Command::Stop)),
            (t_run + duration_s + 1.0, Action::End),
        ]
    }

    /// Seconds from the start of the run to its end (at most), if the timeline ends: the
    /// timeline counts from the tare's end, so the tare's time is allowed for (a slow JR3
    /// stage makes the tare wait: 3 s at F6).
    pub(crate) fn length_s(&self) -> Option<f64> {
        self.bound_s.or_else(|| {
            self.steps.iter().find(|(_, a)| matches!(a, Action::End)).map(|(t, _)| t + TARE_ALLOWANCE_S)
        })
    }

    /// The next action due at controller time `t`, if any (call until `None`; no
    /// allocation). The bell move starts from wherever the arm was tared, so its base is
    /// filled in here.
    pub(crate) fn next_due(&mut self, phase: Phase, t: f64, hold_q: &[f64; N]) -> Option<Action<N>> {
        if self.ready_at.is_none() && phase == Phase::Ready {
            self.ready_at = Some(t);
            if let Some((trajectory, duration_s)) = self.excitation {
                self.steps = Self::lay_out_excitation(trajectory, duration_s, hold_q);
            }
            if let Some((poses, hold_s)) = &self.poses {
                self.steps = Self::lay_out_poses(poses, *hold_s, hold_q);
            }
        }
        let t0 = self.ready_at?;
        let (at, action) = self.steps.get(self.next)?;
        if t - t0 < *at {
            return None;
        }
        let mut action = *action;
        if let Action::Command(Command::Start { trajectory: Some(Trajectory::Bell(b)), .. }) = &mut action {
            b.base = *hold_q;
        }
        self.next += 1;
        Some(action)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kraken_control::trajectory::MAX_HARMONICS;

    /// The poses timeline from where the arm is when ready: start holding, a move to each
    /// pose timed by its distance, the rest there, then stop and end.
    #[test]
    fn poses_move_to_each_pose_and_rest_there() {
        let mut s = Scenario::poses(vec![[1.0], [0.0]], 3.0, [-2.0], [2.0]);
        assert!(s.length_s().unwrap() >= 2.0 * (10.0 + 3.0));
        assert_eq!(s.next_due(Phase::Tare, 0.5, &[0.0]), None);
        let got: Vec<_> = core::iter::from_fn(|| s.next_due(Phase::Ready, 1.0, &[0.0])).collect();
        assert_eq!(got.len(), 2);
        // 1 rad: 2.5 s, then 3 s at rest.
        assert_eq!(got[1], Action::Command(Command::MoveTo { q: [1.0], duration_s: 2.5 }));
        assert_eq!(s.next_due(Phase::Running(Mode::Position), 6.4, &[1.0]), None);
        assert_eq!(
            s.next_due(Phase::Running(Mode::Position), 6.5, &[1.0]),
            Some(Action::Command(Command::MoveTo { q: [0.0], duration_s: 2.5 }))
        );
        assert_eq!(
            s.next_due(Phase::Running(Mode::Position), 12.0, &[0.0]),
            Some(Action::Command(Command::Stop))
        );
        assert_eq!(s.next_due(Phase::Ready, 12.5, &[0.0]), Some(Action::End));
    }

    /// The excitation timeline, laid out from where the arm is when ready: hold, move to
    /// the trajectory's start, stop, the trajectory for its duration, stop, end.
    /// Regression: the default run's "thesis' bell move" used other coefficients. The lab
    /// arm gets eq. 4.2's exactly (a = 3, b = 16, c = 15, pi/2 on joint 1); a slower joint
    /// keeps a and c and is within 80 % of its speed limit.
    #[test]
    fn the_default_run_makes_the_thesis_bell_move() {
        let lab =
            Scenario::<2>::default_run(Mode::CartesianAdmittance, Vec3::zeros(), 2.0 * core::f64::consts::PI);
        let Action::Command(Command::Start { trajectory: Some(Trajectory::Bell(b)), mode: Mode::Position }) =
            lab.steps[0].1
        else {
            panic!("{:?}", lab.steps[0]);
        };
        assert_eq!((b.a_s, b.b, b.c_s, b.amplitude), (3.0, 16, 15.0, [core::f64::consts::FRAC_PI_2, 0.0]));
        // At the top for |t - c| < a, back at rest before the stop.
        assert!((b.at(15.0).q[0] - core::f64::consts::FRAC_PI_2).abs() < 1e-12);
        let stop = lab.steps[1].0;
        assert_eq!(lab.steps[1].1, Action::Command(Command::Stop));
        assert!(
            stop > 18.0 && b.at(stop).q[0].abs() < 1e-5 && b.at(stop).qd[0].abs() < 1e-4,
            "stop at {stop}"
        );
        // Peak speed as the closed form at u = 1: amplitude * 2b / (4a) = 4.19 rad/s.
        let peak = peak_speed(&b);
        assert!((peak / (core::f64::consts::FRAC_PI_2 * 32.0 / 12.0) - 1.0).abs() < 0.02, "{peak}");

        let slow = thesis_bell::<7>(1.0);
        assert_eq!((slow.a_s, slow.c_s), (3.0, 15.0));
        assert!(slow.b < 16 && peak_speed(&slow) <= 0.8);
    }

    #[test]
    fn excitation_moves_to_the_start_then_runs_the_trajectory() {
        let mut a = [[0.0; MAX_HARMONICS]; 1];
        a[0][0] = 0.4; // q(0) = q0 + 0.4
        let f = Fourier { omega_f: 1.0, harmonics: 1, a, b: [[0.0; MAX_HARMONICS]; 1], q0: [0.1] };
        let mut s = Scenario::excitation(f, 20.0, [-2.0], [2.0]);
        assert!(s.length_s().unwrap() >= 20.0 + 10.0);
        assert_eq!(s.next_due(Phase::Tare, 0.5, &[-1.5]), None);
        let here = [-1.5];
        let got: Vec<_> = core::iter::from_fn(|| s.next_due(Phase::Ready, 1.0, &here)).collect();
        assert_eq!(got.len(), 2);
        assert!(matches!(got[0], Action::Command(Command::Start { mode: Mode::Position, trajectory: None })));
        // 2 rad to go: 5 s.
        assert_eq!(got[1], Action::Command(Command::MoveTo { q: [0.5], duration_s: 5.0 }));
        assert_eq!(s.next_due(Phase::Running(Mode::Position), 5.8, &here), None);
        assert_eq!(
            s.next_due(Phase::Running(Mode::Position), 6.95, &here),
            Some(Action::Command(Command::Stop))
        );
        assert_eq!(
            s.next_due(Phase::Ready, 7.0, &here),
            Some(Action::Command(Command::Start {
                mode: Mode::Position,
                trajectory: Some(Trajectory::Fourier(f))
            }))
        );
        assert_eq!(s.next_due(Phase::Running(Mode::Position), 26.9, &here), None);
        assert_eq!(
            s.next_due(Phase::Running(Mode::Position), 27.0, &here),
            Some(Action::Command(Command::Stop))
        );
        assert_eq!(s.next_due(Phase::Ready, 28.0, &here), Some(Action::End));
    }
}
