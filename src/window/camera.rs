//! Cameras: follow the coalition, orbit the hall (drag with the left mouse button, scroll
//! to zoom) or look straight down; `C` cycles between them.

use crate::sim::SimScene;
use crate::sim::coalition::{Agv, CoalitionId};
use bevy::input::mouse::{AccumulatedMouseMotion, AccumulatedMouseScroll};
use bevy::prelude::*;

pub(super) fn plugin(app: &mut App) {
    app.add_systems(Startup, spawn_camera);
    app.add_systems(Update, (cycle_camera, orbit_controls, place_camera).chain());
}

/// How the camera is placed.
#[derive(Resource, Clone, Copy, Debug, PartialEq)]
pub enum CameraMode {
    Follow,
    Orbit {
        yaw: f32,
        pitch: f32,
        distance_m: f32,
    },
    TopDown,
}

impl CameraMode {
    /// The orbit view of a scene of floor size `size_m`, from the south-east.
    pub fn orbit(size_m: f32) -> Self {
        CameraMode::Orbit {
            yaw: 0.6,
            pitch: 0.7,
            distance_m: 0.9 * size_m,
        }
    }

    pub fn label(&self) -> &'static str {
        match self {
            CameraMode::Follow => "follow",
            CameraMode::Orbit { .. } => "orbit",
            CameraMode::TopDown => "top-down",
        }
    }
}

/// The camera a user asks for on the command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum CameraChoice {
    #[default]
    Follow,
    Orbit,
    TopDown,
}

impl CameraChoice {
    pub fn mode(self, size_m: f32) -> CameraMode {
        match self {
            CameraChoice::Follow => CameraMode::Follow,
            CameraChoice::Orbit => CameraMode::orbit(size_m),
            CameraChoice::TopDown => CameraMode::TopDown,
        }
    }
}

#[derive(Component)]
struct MainCamera;

fn spawn_camera(mut commands: Commands) {
    commands.spawn((
        Name::new("camera"),
        MainCamera,
        Camera3d::default(),
        Transform::from_xyz(0.0, 20.0, 30.0),
    ));
}

fn cycle_camera(
    keys: Res<ButtonInput<KeyCode>>,
    scene: Res<SimScene>,
    mut mode: ResMut<CameraMode>,
) {
    if keys.just_pressed(KeyCode::KeyC) {
        let size = scene.room.size_x_m.max(scene.room.size_z_m);
        *mode = match *mode {
            CameraMode::Follow => CameraMode::orbit(size),
            CameraMode::Orbit { .. } => CameraMode::TopDown,
            CameraMode::TopDown => CameraMode::Follow,
        };
    }
}

fn orbit_controls(
    buttons: Res<ButtonInput<MouseButton>>,
    motion: Res<AccumulatedMouseMotion>,
    scroll: Res<AccumulatedMouseScroll>,
    mut mode: ResMut<CameraMode>,
) {
    if let CameraMode::Orbit {
        yaw,
        pitch,
        distance_m,
    } = &mut *mode
    {
        if buttons.pressed(MouseButton::Left) {
            *yaw -= motion.delta.x * 0.005;
            *pitch = (*pitch + motion.delta.y * 0.005).clamp(0.05, 1.5);
        }
        *distance_m = (*distance_m * (1.0 - 0.1 * scroll.delta.y)).clamp(3.0, 200.0);
    }
}

fn place_camera(
    mode: Res<CameraMode>,
    scene: Res<SimScene>,
    agv: Query<(&Transform, &CoalitionId), (With<Agv>, Without<MainCamera>)>,
    mut camera: Query<&mut Transform, With<MainCamera>>,
) {
    let Ok(mut camera) = camera.single_mut() else {
        return;
    };
    let size = scene.room.size_x_m.max(scene.room.size_z_m);
    *camera = match *mode {
        CameraMode::Follow => {
            // The follow camera follows coalition 0, the one the pilot drives.
            let target = agv
                .iter()
                .find(|(_, id)| id.0 == 0)
                .map_or(Vec3::ZERO, |(t, _)| t.translation);
            // Behind and above, kept inside the walls so they never fill the view.
            let room = &scene.room;
            let mut eye = target + Vec3::new(0.0, 8.0, 10.0);
            eye.x = eye
                .x
                .clamp(-room.size_x_m / 2.0 + 1.0, room.size_x_m / 2.0 - 1.0);
            eye.z = eye
                .z
                .clamp(-room.size_z_m / 2.0 + 1.0, room.size_z_m / 2.0 - 1.0);
            eye.y = eye.y.min(room.height_m + 4.0);
            Transform::from_translation(eye).looking_at(target + Vec3::Y, Vec3::Y)
        }
        CameraMode::Orbit {
            yaw,
            pitch,
            distance_m,
        } => {
            let eye = Vec3::new(
                yaw.sin() * pitch.cos(),
                pitch.sin(),
                yaw.cos() * pitch.cos(),
            ) * distance_m;
            Transform::from_translation(eye).looking_at(Vec3::ZERO, Vec3::Y)
        }
        CameraMode::TopDown => {
            Transform::from_xyz(0.0, 1.25 * size, 0.0).looking_at(Vec3::ZERO, Vec3::NEG_Z)
        }
    };
}
