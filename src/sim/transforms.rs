//! Transform propagation for the simulation, serial in every build. Bevy's `multi_threaded`
//! feature (which the window turns on) swaps `sync_simple_transforms`,
//! `mark_dirty_trees` and `propagate_parent_transforms` for parallel versions that open a
//! task-pool scope with worker tasks and channels on every call; bevy_rapier runs them in
//! its `SyncBackend` set each physics step. For a coalition's handful of bodies that costs
//! far more than the work, and the vectorised envs already use every core (issue 29: the
//! windowed binary stepped the simulation 2.9× slower than the headless one).
//!
//! [`plugin`] adds bevy_rapier's `SyncBackend` systems (as
//! `RapierPhysicsPlugin::get_systems(PhysicsSet::SyncBackend)` lists them in bevy_rapier
//! 0.36) with these serial copies of Bevy 0.19's single-threaded implementations in place of
//! the transform pair, so both builds run the same code and step the same trajectories.
//! The serial propagation walks the hierarchy with a stack instead of Bevy's recursion and
//! needs no `unsafe`: it visits one tree at a time.

use bevy::prelude::*;
use bevy::transform::components::TransformTreeChanged;
use bevy::transform::systems::StaticTransformOptimizations;
use bevy_rapier3d::plugin::context::RapierContextSimulation;
use bevy_rapier3d::plugin::systems;
use bevy_rapier3d::plugin::{
    PhysicsSet, RapierBevyComponentApply, RapierConfiguration, RapierTransformPropagateSet,
};

/// Adds bevy_rapier's `SyncBackend` systems to `schedule`, with the serial transform
/// systems of this file. The physics plugin must be added with `SyncBackend` left out of
/// its `with_physics_sets_systems`.
pub fn plugin(app: &mut App, schedule: impl bevy::ecs::schedule::ScheduleLabel + Clone) {
    app.add_systems(
        schedule,
        (
            (
                setup_rapier_configuration,
                systems::update_character_controls,
            )
                .chain()
                .in_set(PhysicsSet::SyncBackend),
            (
                mark_dirty_trees,
                sync_simple_transforms,
                propagate_parent_transforms,
            )
                .chain()
                .in_set(RapierTransformPropagateSet),
            (
                (
                    systems::on_add_entity_with_parent,
                    systems::on_change_context,
                    systems::sync_removals,
                    systems::init_rigid_bodies,
                    systems::init_colliders,
                    systems::init_joints,
                )
                    .chain()
                    .in_set(PhysicsSet::SyncBackend),
                (
                    (
                        systems::apply_scale.in_set(RapierBevyComponentApply),
                        systems::apply_collider_user_changes.in_set(RapierBevyComponentApply),
                    )
                        .chain(),
                    systems::apply_joint_user_changes.in_set(RapierBevyComponentApply),
                ),
                systems::apply_initial_rigid_body_impulses.in_set(RapierBevyComponentApply),
                systems::apply_rigid_body_user_changes.in_set(RapierBevyComponentApply),
            )
                .chain(),
        )
            .chain(),
    );
}

/// bevy_rapier's `setup_rapier_configuration` (private there): a context spawned without
/// a configuration gets the default one for its length unit.
fn setup_rapier_configuration(
    mut commands: Commands,
    contexts: Query<(Entity, &RapierContextSimulation), Without<RapierConfiguration>>,
) {
    for (entity, context) in contexts.iter() {
        commands.entity(entity).insert(RapierConfiguration::new(
            context.integration_parameters.length_unit,
        ));
    }
}

/// Bevy's serial `mark_dirty_trees`: marks the ancestors of each changed entity, so the
/// static-scene optimisation knows which trees moved.
fn mark_dirty_trees(
    changed: Query<Entity, Or<(Changed<Transform>, Changed<ChildOf>, Added<GlobalTransform>)>>,
    mut orphaned: RemovedComponents<ChildOf>,
    mut transforms: Query<&mut TransformTreeChanged>,
    parents: Query<&ChildOf>,
    static_optimizations: Res<StaticTransformOptimizations>,
) {
    if !static_optimizations.is_enabled() {
        return;
    }
    for entity in changed.iter().chain(orphaned.read()) {
        let mut next = entity;
        while let Ok(mut tree) = transforms.get_mut(next) {
            if tree.is_changed() && !tree.is_added() {
                // This part of the tree has been processed already.
                break;
            }
            tree.set_changed();
            match parents.get(next) {
                Ok(parent) => next = parent.parent(),
                Err(_) => break,
            }
        }
    }
}

/// Bevy's `sync_simple_transforms`, serial: entities outside any hierarchy.
fn sync_simple_transforms(
    mut query: ParamSet<(
        Query<
            (&Transform, &mut GlobalTransform),
            (
                Or<(Changed<Transform>, Added<GlobalTransform>)>,
                Without<ChildOf>,
                Without<Children>,
            ),
        >,
        Query<(Ref<Transform>, &mut GlobalTransform), (Without<ChildOf>, Without<Children>)>,
    )>,
    mut orphaned: RemovedComponents<ChildOf>,
) {
    for (transform, mut global_transform) in query.p0().iter_mut() {
        *global_transform = GlobalTransform::from(*transform);
    }
    let mut query = query.p1();
    let mut iter = query.iter_many_mut(orphaned.read());
    while let Some((transform, mut global_transform)) = iter.fetch_next() {
        if !transform.is_changed() && !global_transform.is_added() {
            *global_transform = GlobalTransform::from(*transform);
        }
    }
}

/// Bevy's serial `propagate_parent_transforms`: each root's global transform when it
/// changed, then its descendants', each recomputed where it or an ancestor changed.
fn propagate_parent_transforms(
    mut roots: Query<(Entity, &Children, Ref<Transform>, &mut GlobalTransform), Without<ChildOf>>,
    mut orphaned: RemovedComponents<ChildOf>,
    mut nodes: Query<(Ref<Transform>, &mut GlobalTransform, Option<&Children>), With<ChildOf>>,
    child_of: Query<(Entity, Ref<ChildOf>), With<GlobalTransform>>,
    mut orphaned_entities: Local<Vec<Entity>>,
    mut stack: Local<Vec<(Entity, GlobalTransform, bool)>>,
) {
    orphaned_entities.clear();
    orphaned_entities.extend(orphaned.read());
    orphaned_entities.sort_unstable();
    for (entity, children, transform, mut global_transform) in roots.iter_mut() {
        let changed = transform.is_changed()
            || global_transform.is_added()
            || orphaned_entities.binary_search(&entity).is_ok();
        if changed {
            *global_transform = GlobalTransform::from(*transform);
        }
        push_children(
            &mut stack,
            &child_of,
            children,
            entity,
            *global_transform,
            changed,
        );
        while let Some((node, parent_global, parent_changed)) = stack.pop() {
            let Ok((transform, mut global_transform, children)) = nodes.get_mut(node) else {
                continue;
            };
            let changed = parent_changed || transform.is_changed() || global_transform.is_added();
            if changed {
                *global_transform = parent_global.mul_transform(*transform);
            }
            if let Some(children) = children {
                push_children(
                    &mut stack,
                    &child_of,
                    children,
                    node,
                    *global_transform,
                    changed,
                );
            }
        }
    }
}

/// Queues `parent`'s children with its global transform; panics on a malformed hierarchy
/// (a child whose `ChildOf` names another parent), as Bevy does.
fn push_children(
    stack: &mut Vec<(Entity, GlobalTransform, bool)>,
    child_of: &Query<(Entity, Ref<ChildOf>), With<GlobalTransform>>,
    children: &Children,
    parent: Entity,
    parent_global: GlobalTransform,
    changed: bool,
) {
    for (child, of) in child_of.iter_many(children) {
        assert_eq!(
            of.parent(),
            parent,
            "Malformed hierarchy: a child's ChildOf names another parent"
        );
        stack.push((child, parent_global, changed || of.is_changed()));
    }
}
