//! Rerun glue: recording streams (a `.rrd` file or a live viewer) and what the toy logs.
//! Series names are fixed so runs compare: `toy/<method>/{actions,mean,mean_norm,std}`
//! on the `iteration` timeline.

use crate::learn::toy::{ToyIteration, mean_norm};
use rerun::{Color, Points2D, RecordingStream, RecordingStreamBuilder, Scalars};
use std::path::Path;
use std::sync::Arc;
use std::time::Duration;

/// A recording that writes `path`.
pub fn to_file(app: &'static str, path: &Path) -> Result<RecordingStream, String> {
    RecordingStreamBuilder::new(app)
        .save(path)
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Logs one Fig. 1 panel: per iteration, the sampled actions coloured by the sign of
/// their advantage (green positive, red negative), the policy mean, ‖μ‖ and σ.
pub fn log_toy_panel(
    rec: &RecordingStream,
    method: &str,
    history: &[ToyIteration],
) -> Result<(), String> {
    let err = |e: rerun::RecordingStreamError| e.to_string();
    rec.log_static(
        format!("toy/{method}/optimum"),
        &Points2D::new([[0.0f32, 0.0]]).with_radii([0.03]),
    )
    .map_err(err)?;
    let (positive, negative) = (Color::from_rgb(40, 200, 70), Color::from_rgb(220, 50, 50));
    for (i, it) in history.iter().enumerate() {
        rec.set_time_sequence("iteration", i as i64);
        let colors: Vec<Color> = it
            .advantages
            .iter()
            .map(|a| if *a > 0.0 { positive } else { negative })
            .collect();
        rec.log(
            format!("toy/{method}/actions"),
            &Points2D::new(it.actions.clone())
                .with_colors(colors)
                .with_radii([0.01]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/mean"),
            &Points2D::new([it.mean])
                .with_radii([0.04])
                .with_colors([Color::WHITE]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/mean_norm"),
            &Scalars::new([f64::from(mean_norm(it))]),
        )
        .map_err(err)?;
        rec.log(
            format!("toy/{method}/std"),
            &Scalars::new([f64::from(it.std[0])]),
        )
        .map_err(err)?;
    }
    Ok(())
}

/// A training run's Rerun log. Series (timeline `step`, env steps; the `episode/*` ones
/// also on timeline `episode`):
/// - `episode/reward` (the environment's return), `episode/steps`, `episode/collisions`,
///   `episode/completion` (share of targets collected);
/// - `policy/std/<action>` (mean exploration std per action entry);
/// - `loss/<network>`: `value`, `policy` (PPO) or `policy_mean` and `policy_variance`
///   (PPO-CMA), `discriminator`, `bc`;
/// - `discriminator/expert_accuracy`, `discriminator/policy_accuracy`,
///   `gail/imitation_reward/policy`, `gail/imitation_reward/expert`;
/// - `diagnostics/positive_advantages`, `diagnostics/clipped_actions`,
///   `diagnostics/saturated_means`, `diagnostics/explained_variance` (the critic's);
/// - `perf/sps` (env steps per second, end to end);
/// - `world/racks`, `world/room` (static) and `world/trajectory/{agv,uav}` (one of env
///   0's episodes every few, on timeline `episode`).
pub struct TrainLog {
    rec: Option<RecordingStream>,
    trajectory_every: u64,
    env0_episodes: u64,
    /// The live stream's connection, watched so that its loss is said once.
    live: Option<(String, Arc<rerun::sink::GrpcSink>)>,
    lost: bool,
}

/// A gRPC sink the log keeps a handle on, to ask whether the viewer is still there.
struct WatchedSink(Arc<rerun::sink::GrpcSink>);

impl rerun::sink::LogSink for WatchedSink {
    fn send(&self, msg: rerun::log::LogMsg) {
        self.0.send(msg);
    }

    fn flush_blocking(&self, timeout: Duration) -> Result<(), rerun::sink::SinkFlushError> {
        self.0.flush_blocking(timeout)
    }
}

/// A recording streaming to the viewer or server at `url`, and the sink to watch.
fn connect_watched(
    builder: RecordingStreamBuilder,
    url: &str,
) -> Result<(RecordingStream, Arc<rerun::sink::GrpcSink>), String> {
    use rerun::external::re_uri::RedapUri;
    let cannot =
        |e: &dyn std::fmt::Display| format!("cannot connect to the Rerun viewer at {url}: {e}");
    let uri = match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => uri,
        Ok(_) => {
            return Err(cannot(
                &"not a proxy address (rerun+http://HOST:PORT/proxy)",
            ));
        }
        Err(e) => return Err(cannot(&e)),
    };
    let sink = Arc::new(rerun::sink::GrpcSink::new(uri));
    let rec = builder.buffered().map_err(|e| cannot(&e))?;
    rec.set_sink(Box::new(WatchedSink(sink.clone())));
    Ok((rec, sink))
}

/// Where a training run's log goes and what it holds, as `train` was asked (`--rrd`,
/// `--rerun [URL]`, `--recording`, `--trajectory-every`).
pub struct LogRequest<'a> {
    pub scene: &'a crate::scene::Scene,
    pub rrd: Option<&'a Path>,
    /// `Some(None)`: spawn a viewer; `Some(Some(url))`: stream to one.
    pub rerun: Option<Option<&'a str>>,
    pub recording: Option<&'a str>,
    pub trajectory_every: u64,
}

impl TrainLog {
    pub fn open(options: &LogRequest) -> Result<TrainLog, String> {
        let builder = || {
            let builder = RecordingStreamBuilder::new("agvuav-train");
            match options.recording {
                Some(id) => builder.recording_id(id).recording_name(id),
                None => builder,
            }
        };
        let mut live = None;
        let rec = match (options.rrd, options.rerun) {
            (Some(path), _) => Some(
                builder()
                    .save(path)
                    .map_err(|e| format!("cannot write {}: {e}", path.display()))?,
            ),
            (None, Some(Some(url))) => {
                let (rec, sink) = connect_watched(builder(), url)?;
                live = Some((url.to_string(), sink));
                Some(rec)
            }
            (None, Some(None)) => Some(builder().spawn().map_err(|e| {
                format!("cannot start the Rerun viewer (pip install rerun-sdk==0.36.3): {e}")
            })?),
            (None, None) => None,
        };
        if let Some(rec) = &rec {
            log_scene(rec, options.scene).map_err(|e| e.to_string())?;
            paper_blueprint()
                .send(rec, rerun::blueprint::BlueprintActivation::default())
                .map_err(|e| e.to_string())?;
        }
        Ok(TrainLog {
            rec,
            trajectory_every: options.trajectory_every.max(1),
            env0_episodes: 0,
            live,
            lost: false,
        })
    }

    /// Logs one iteration's series and its episodes.
    pub fn iteration(
        &mut self,
        report: &crate::learn::report::IterationReport,
    ) -> Result<(), String> {
        self.say_if_the_stream_was_lost();
        let Some(rec) = &self.rec else {
            return Ok(());
        };
        let err = |e: rerun::RecordingStreamError| e.to_string();
        let scalar = |path: &str, v: f64| rec.log(path, &Scalars::new([v])).map_err(err);
        for e in &report.episodes {
            rec.set_time_sequence("step", e.at_step as i64);
            rec.set_time_sequence("episode", e.index as i64);
            scalar("episode/reward", e.env_return)?;
            scalar("episode/steps", f64::from(e.steps))?;
            scalar("episode/collisions", f64::from(e.collisions))?;
            scalar("episode/completion", f64::from(e.completion))?;
            if let Some(path) = &e.path {
                if self.env0_episodes.is_multiple_of(self.trajectory_every) && path.len() > 1 {
                    for (i, who) in ["agv", "uav"].into_iter().enumerate() {
                        let points: Vec<[f32; 3]> = path.iter().map(|p| p[i]).collect();
                        let color = if i == 0 {
                            Color::from_rgb(40, 140, 230)
                        } else {
                            Color::from_rgb(240, 200, 30)
                        };
                        rec.log(
                            format!("world/trajectory/{who}"),
                            &rerun::LineStrips3D::new([points]).with_colors([color]),
                        )
                        .map_err(err)?;
                    }
                }
                self.env0_episodes += 1;
            }
        }
        rec.reset_time();
        rec.set_time_sequence("step", report.env_steps as i64);
        for (j, std) in report.policy_std.iter().enumerate() {
            let name = crate::sim::ACTION_NAMES.get(j).copied().unwrap_or("action");
            scalar(&format!("policy/std/{name}"), f64::from(*std))?;
        }
        for (name, loss) in &report.losses {
            if loss.is_finite() {
                scalar(&format!("loss/{name}"), f64::from(*loss))?;
            }
        }
        if let Some(d) = &report.discriminator {
            scalar(
                "discriminator/expert_accuracy",
                f64::from(d.expert_accuracy),
            )?;
            scalar(
                "discriminator/policy_accuracy",
                f64::from(d.policy_accuracy),
            )?;
        }
        if let Some((policy, expert)) = report.imitation_reward {
            scalar("gail/imitation_reward/policy", f64::from(policy))?;
            scalar("gail/imitation_reward/expert", f64::from(expert))?;
        }
        let diag = &report.diagnostics;
        scalar(
            "diagnostics/clipped_actions",
            f64::from(diag.clipped_actions),
        )?;
        scalar(
            "diagnostics/saturated_means",
            f64::from(diag.saturated_means),
        )?;
        if let Some(share) = diag.positive_advantages {
            scalar("diagnostics/positive_advantages", f64::from(share))?;
        }
        if let Some(ev) = diag.explained_variance {
            scalar("diagnostics/explained_variance", f64::from(ev))?;
        }
        let seconds = report.rollout_seconds + report.update_seconds;
        if seconds > 0.0 {
            scalar("perf/sps", report.samples as f64 / seconds)?;
        }
        Ok(())
    }

    /// Once: a live viewer that went away is a warning, not an error; training goes on
    /// and its series stay in `progress.jsonl` (and the checkpoint is written as usual).
    fn say_if_the_stream_was_lost(&mut self) {
        use rerun::sink::GrpcSinkConnectionState;
        let Some((url, sink)) = &self.live else {
            return;
        };
        if let GrpcSinkConnectionState::Disconnected(why) = sink.status() {
            if !self.lost {
                let why = why.err().map(|e| format!(" ({e})")).unwrap_or_default();
                eprintln!(
                    "\nwarning: the Rerun stream to {url} was lost{why}; training goes on without it \
                     (the series stay in progress.jsonl)"
                );
            }
            self.lost = true;
        }
    }

    pub fn finish(&mut self) -> Result<(), String> {
        self.say_if_the_stream_was_lost();
        if let Some(rec) = &self.rec {
            // A lost viewer is not waited for.
            let timeout = if self.live.is_some() {
                Duration::from_secs(5)
            } else {
                Duration::MAX
            };
            match rec.flush_with_timeout(timeout) {
                Err(_) if self.lost => {}
                Err(e) if self.live.is_some() => {
                    eprintln!("warning: not every series reached the Rerun viewer: {e}")
                }
                Err(e) => return Err(e.to_string()),
                Ok(()) => {}
            }
        }
        Ok(())
    }
}

/// The viewer's layout for a training run, panels as the paper's figures: reward
/// (Fig. 5), steps (Figs. 6, 9b), collisions (Fig. 8), completion (Fig. 9a), exploration
/// std (Fig. 3), then the learner's health and env 0's paths. With several runs open
/// (`rerun runs/*/train-*.rrd`) each recording uses it.
pub fn paper_blueprint() -> rerun::blueprint::Blueprint {
    use rerun::blueprint::{Blueprint, Grid, Spatial3DView, TimeSeriesView};
    let series = |name: &str, origin: &str| TimeSeriesView::new(name).with_origin(origin).into();
    Blueprint::new(
        Grid::new([
            series("Fig. 5 accumulated reward per episode", "episode/reward"),
            series("Figs. 6, 9b steps per episode", "episode/steps"),
            series("Fig. 8 collisions per episode", "episode/collisions"),
            series("Fig. 9a completion rate", "episode/completion"),
            series("Fig. 3 exploration std", "policy/std"),
            series("losses", "loss"),
            series("discriminator", "discriminator"),
            series("diagnostics", "diagnostics"),
            Spatial3DView::new("env 0").with_origin("world").into(),
        ])
        .with_grid_columns(3),
    )
}

/// The room's floor outline and the racks as boxes (static).
fn log_scene(
    rec: &RecordingStream,
    scene: &crate::scene::Scene,
) -> Result<(), rerun::RecordingStreamError> {
    let centers: Vec<[f32; 3]> = scene
        .racks
        .iter()
        .map(|r| [r.center_m.0, r.size_m[1] / 2.0, r.center_m.1])
        .collect();
    let halves: Vec<[f32; 3]> = scene
        .racks
        .iter()
        .map(|r| [r.size_m[0] / 2.0, r.size_m[1] / 2.0, r.size_m[2] / 2.0])
        .collect();
    rec.log_static(
        "world/racks",
        &rerun::Boxes3D::from_centers_and_half_sizes(centers, halves)
            .with_colors([Color::from_rgb(150, 110, 70)]),
    )?;
    let (x, z) = (scene.room.size_x_m / 2.0, scene.room.size_z_m / 2.0);
    rec.log_static(
        "world/room",
        &rerun::LineStrips3D::new([[
            [-x, 0.0, -z],
            [x, 0.0, -z],
            [x, 0.0, z],
            [-x, 0.0, z],
            [-x, 0.0, -z],
        ]]),
    )?;
    Ok(())
}
