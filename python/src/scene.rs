//! Scenes by bundled name (`"small"`, `"warehouse"`, `"warehouse-free"`, `"warehouse-2x"`,
//! `"warehouse-shelves"`, `"warehouse-wall"`, compiled in, so registered envs work from any folder) or by path to a `.ron` file; errors become Python exceptions.

use agvuav::scene::Scene;
use agvuav::sim::obs::ObsLayout;
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use std::path::Path;
use std::sync::Arc;

const BUNDLED: [(&str, &str, &str); 6] = [
    (
        "small",
        "scenes/small.ron",
        include_str!("../../scenes/small.ron"),
    ),
    (
        "warehouse",
        "scenes/warehouse.ron",
        include_str!("../../scenes/warehouse.ron"),
    ),
    (
        "warehouse-free",
        "scenes/warehouse-free.ron",
        include_str!("../../scenes/warehouse-free.ron"),
    ),
    (
        "warehouse-2x",
        "scenes/warehouse-2x.ron",
        include_str!("../../scenes/warehouse-2x.ron"),
    ),
    (
        "warehouse-shelves",
        "scenes/warehouse-shelves.ron",
        include_str!("../../scenes/warehouse-shelves.ron"),
    ),
    (
        "warehouse-wall",
        "scenes/warehouse-wall.ron",
        include_str!("../../scenes/warehouse-wall.ron"),
    ),
];

/// The names `Env(scene=…)` accepts besides a path.
#[pyfunction]
pub fn bundled_scenes() -> Vec<&'static str> {
    BUNDLED.iter().map(|(name, _, _)| *name).collect()
}

/// A bundled scene by name, else the scene file at `scene`.
pub fn resolve(scene: &str) -> PyResult<Arc<Scene>> {
    let loaded = if let Some((_, origin, text)) = BUNDLED.iter().find(|(n, _, _)| *n == scene) {
        Scene::from_ron_str(text, Path::new(origin))
    } else {
        let path = Path::new(scene);
        if !path.is_file() {
            return Err(PyFileNotFoundError::new_err(format!(
                "no scene file {scene:?} (and not a bundled scene: {})",
                bundled_scenes().join(", ")
            )));
        }
        Scene::load(path)
    };
    loaded
        .map(Arc::new)
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The layout's names and per-entry bounds, for gymnasium's `Box` spaces.
pub fn layout_lists(layout: &ObsLayout) -> (Vec<String>, Vec<f32>, Vec<f32>) {
    let names = layout.names();
    let low = layout.entries.iter().map(|e| e.low).collect();
    let high = layout.entries.iter().map(|e| e.high).collect();
    (names, low, high)
}

/// The action's entries of `scene`, as Python strings.
pub fn action_name_list(scene: &Scene) -> Vec<String> {
    scene.action_names().iter().map(|n| n.to_string()).collect()
}

/// Ok for a one-coalition scene; the Python envs are single-agent, so a scene with several
/// coalitions is refused with the reason.
pub fn single_coalition(scene: &Scene) -> PyResult<()> {
    if scene.coalitions > 1 {
        return Err(PyValueError::new_err(format!(
            "scene {:?} has {} coalitions: agvuav.Env and agvuav.VectorEnv drive one coalition; \
             train several with `agvuav train` (one shared policy)",
            scene.name, scene.coalitions
        )));
    }
    Ok(())
}
