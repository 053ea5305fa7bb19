//! The HUD (egui): step, episode return and the last step's reward terms, collisions,
//! targets left, the mode, the action, and the controls; `H` hides and shows it.

use super::autopilot::Autopilot;
use super::camera::CameraMode;
use super::input::PilotInput;
use super::live::LiveTraining;
use super::recorder::Recorder;
use super::replay::Replayer;
use super::session::Session;
use crate::sim::SimScene;
use crate::sim::coalition::{CoalitionId, Uav};
use crate::sim::episode::{Episodes, StepInfo, StepInfos};
use bevy::prelude::*;
use bevy_egui::{EguiContexts, EguiPrimaryContextPass, egui};

pub(super) fn plugin(app: &mut App) {
    app.init_resource::<ShowHud>();
    app.add_systems(Update, toggle_hud);
    app.add_systems(EguiPrimaryContextPass, draw_hud.run_if(hud_shown));
}

/// Whether the HUD is drawn (`--no-hud` starts without it, `H` toggles it).
#[derive(Resource, Clone, Copy, Debug)]
pub struct ShowHud(pub bool);

impl Default for ShowHud {
    fn default() -> Self {
        ShowHud(true)
    }
}

fn toggle_hud(keys: Res<ButtonInput<KeyCode>>, mut show: ResMut<ShowHud>) {
    if keys.just_pressed(KeyCode::KeyH) {
        show.0 = !show.0;
    }
}

fn hud_shown(show: Res<ShowHud>) -> bool {
    show.0
}

const CONTROLS: &[(&str, &str)] = &[
    ("W A S D / arrows", "drive the AGV"),
    ("R / Space, F / L-Shift", "UAV up, down"),
    ("gamepad", "left stick drives, right stick or triggers lift"),
    (
        "I J K L (free flight)",
        "fly the UAV (gamepad: right stick; triggers lift)",
    ),
    ("C", "cycle camera (follow, orbit, top-down)"),
    ("mouse drag, wheel", "orbit, zoom"),
    ("G", "show rays"),
    ("H", "hide this panel (H again shows it)"),
    ("P", "pause (N: one step while paused)"),
    ("Delete", "discard the episode (record)"),
    ("+ / -", "replay faster, slower"),
    ("Backspace", "reset the episode"),
];

fn draw_hud(
    mut contexts: EguiContexts,
    scene: Res<SimScene>,
    session: Res<Session>,
    episodes: Res<Episodes>,
    infos: Res<StepInfos>,
    pilot: Res<PilotInput>,
    camera: Res<CameraMode>,
    recorder: Option<Res<Recorder>>,
    replay: Option<Res<Replayer>>,
    autopilot: Option<Res<Autopilot>>,
    live: Option<Res<LiveTraining>>,
    uavs: Query<(&Uav, &CoalitionId)>,
) -> Result {
    let ctx = contexts.ctx_mut()?;
    let first_uav = uavs.iter().find(|(_, id)| id.0 == 0).map(|(u, _)| *u);
    egui::Window::new("agvuav")
        .default_pos([8.0, 8.0])
        .resizable(false)
        .show(ctx, |ui| {
            let mode = ModeViews {
                recorder: recorder.as_deref(),
                replay: replay.as_deref(),
                live: live.as_deref(),
                autopilot: autopilot.as_deref(),
            };
            mode_section(ui, &scene, &session, &camera, &mode);
            episode_section(ui, &scene, &session, &episodes, &infos, first_uav);
            last_step_section(ui, &scene, &session, &infos[0], &pilot);
            controls_section(ui);
        });
    Ok(())
}

/// The resources of the window's mode, those it has.
struct ModeViews<'a> {
    recorder: Option<&'a Recorder>,
    replay: Option<&'a Replayer>,
    live: Option<&'a LiveTraining>,
    autopilot: Option<&'a Autopilot>,
}

/// The mode, the camera, a notice, and what the mode shows (recording, replay, training
/// beside the window, the policy driving).
fn mode_section(
    ui: &mut egui::Ui,
    scene: &SimScene,
    session: &Session,
    camera: &CameraMode,
    mode: &ModeViews,
) {
    let ModeViews {
        recorder,
        replay,
        live,
        autopilot,
    } = mode;
    let paused = if session.paused { " (paused)" } else { "" };
    ui.label(format!(
        "mode: {}{paused}   camera: {}",
        session.mode.label(),
        camera.label()
    ));
    if let Some(notice) = &session.notice {
        ui.colored_label(egui::Color32::YELLOW, notice);
    }
    if let Some(r) = &recorder {
        ui.label(format!("recorded {} / {}", r.recorded(), r.target_steps));
        ui.add(egui::ProgressBar::new(
            r.recorded() as f32 / r.target_steps.max(1) as f32,
        ));
        ui.label(format!("to {}", r.path().display()));
    }
    if let Some(r) = &replay {
        ui.label(format!(
            "replay step {} / {}   speed ×{}",
            r.cursor,
            r.demo.steps.len(),
            r.speed
        ));
        ui.label(format!(
            "largest difference from the recording {:.1e}",
            r.max_divergence
        ));
    }
    if let Some(l) = &live {
        ui.label("training: the window shows env 0; closing it stops the run with a checkpoint");
        ui.label(&l.progress);
        if let Some(done) = &l.finished {
            ui.colored_label(egui::Color32::YELLOW, done);
        }
    }
    if let Some(a) = &autopilot {
        ui.label(format!("policy {}", a.label));
        if a.pilot_in_control {
            ui.colored_label(
                egui::Color32::YELLOW,
                "you have control: let go to hand back",
            );
        } else {
            ui.label("the policy drives: press a key or move a stick to take over");
        }
        ui.label(format!(
            "policy action {}   value {:+.1}",
            action_text(&a.action, scene),
            a.value
        ));
    }
}

/// Coalition 0's episode: step, return, the UAV, collisions and targets; a table per
/// coalition in scenes with several.
fn episode_section(
    ui: &mut egui::Ui,
    scene: &SimScene,
    session: &Session,
    episodes: &Episodes,
    infos: &StepInfos,
    first_uav: Option<Uav>,
) {
    let episode = episodes[0];
    let team_collected: u32 = episodes.iter().map(|e| e.targets_collected).sum();
    ui.label(format!(
        "episode {}   step {} / {}",
        session.episodes, episode.step, scene.episode.max_steps
    ));
    ui.label(format!("return {:.2}", episode.episode_return));
    if let (Some(range), Some(uav)) = (scene.uav.mode.range_m(), first_uav) {
        ui.label(if uav.carried {
            format!("UAV on the AGV (lift {:.2} m)", uav.lift_m)
        } else {
            format!(
                "UAV flying {:.1} of {range:.0} m out, lift {:.2} m: the AGV waits",
                uav.offset_m.length(),
                uav.lift_m
            )
        });
    }
    ui.label(format!(
        "collisions {}   targets left {} / {}",
        episode.collisions,
        (scene.targets.len() as u32).saturating_sub(team_collected),
        scene.targets.len()
    ));
    if episodes.len() > 1 {
        coalition_table(ui, episodes, infos);
    }
}

/// The last step's reward terms and the action applied.
fn last_step_section(
    ui: &mut egui::Ui,
    scene: &SimScene,
    session: &Session,
    info: &StepInfo,
    pilot: &PilotInput,
) {
    egui::CollapsingHeader::new("last step")
        .default_open(true)
        .show(ui, |ui| {
            egui::Grid::new("terms").show(ui, |ui| {
                for (name, value) in [
                    ("AGV step", info.agv_step),
                    ("UAV airborne", info.uav_airborne),
                    ("collision", info.collision),
                    ("target", info.target),
                    ("all targets", info.all_targets),
                    ("reward", info.reward),
                ] {
                    ui.label(name);
                    ui.label(format!("{value:+.2}"));
                    ui.end_row();
                }
            });
            ui.label(format!(
                "action {}  ({:?})",
                action_text(&session.last_action, scene),
                pilot.source
            ));
        });
}

/// The key map, folded.
fn controls_section(ui: &mut egui::Ui) {
    egui::CollapsingHeader::new("controls")
        .default_open(false)
        .show(ui, |ui| {
            egui::Grid::new("controls").show(ui, |ui| {
                for (key, what) in CONTROLS {
                    ui.label(*key);
                    ui.label(*what);
                    ui.end_row();
                }
            });
        });
}

/// One row per coalition (scenes with several): its return, contacts, pick-ups and last
/// reward. The figures above are coalition 0's, the one the pilot drives.
fn coalition_table(ui: &mut egui::Ui, episodes: &Episodes, infos: &StepInfos) {
    egui::CollapsingHeader::new("coalitions")
        .default_open(true)
        .show(ui, |ui| {
            egui::Grid::new("coalitions").show(ui, |ui| {
                for head in ["", "return", "collisions", "targets", "reward"] {
                    ui.label(head);
                }
                ui.end_row();
                for (i, (e, s)) in episodes.iter().zip(infos.iter()).enumerate() {
                    let who = if i == 0 {
                        "0 (pilot)".to_string()
                    } else {
                        i.to_string()
                    };
                    ui.label(who);
                    ui.label(format!("{:.2}", e.episode_return));
                    ui.label(e.collisions.to_string());
                    ui.label(e.targets_collected.to_string());
                    ui.label(format!("{:+.2}", s.reward));
                    ui.end_row();
                }
            });
        });
}

/// An action as the HUD shows it: the paper's `a_x a_y a_z`, then in a `Free` scene the
/// UAV's horizontal entries.
fn action_text(a: &crate::sim::Action, scene: &crate::scene::Scene) -> String {
    let mut text = format!("a_x {:+.2}  a_y {:+.2}  a_z {:+.2}", a[0], a[1], a[2]);
    if !scene.uav.mode.is_tethered() {
        text += &format!("  uav a_x {:+.2}  a_y {:+.2}", a[3], a[4]);
    }
    text
}
