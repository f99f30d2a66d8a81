"""Building the training environment and the network spec from a config."""

from __future__ import annotations

from npc_sdk.runtime.contract import linear_size
from npc_sdk.runtime.route import RouteParams
from npc_sdk.sim_reference.env import NavEnv
from npc_sdk.sim_reference.family import SceneFamily
from npc_sdk.train.config import TrainConfig
from npc_sdk.train.models import ModelSpec

__all__ = ["make_env", "model_spec"]


def make_env(
    config: TrainConfig,
    *,
    random_obstacles: int | None = None,
    props: int | None = None,
    replan: bool | None = None,
    test: bool = False,
    route_params: RouteParams | None = None,
    prop_layout: str | None = None,
    route_source: str | None = None,
) -> NavEnv | SceneFamily:
    """A NavEnv as the config describes (``random_obstacles``, ``props``, ``replan`` and
    ``prop_layout`` override the config, for the test phase; ``test``: the test phase's task
    distribution, no training emphasis: no jump share, starts in the spawn regions, the sim's object
    codes, props coded ``obstacle``; ``route_source`` overrides the config's). With ``env.scenes``,
    training gets a :class:`~npc_sdk.sim_reference.family.SceneFamily` of ``scene`` and those; the
    test phase plays ``scene`` alone."""
    scenes = [config.env.scene] if test else [config.env.scene, *config.env.scenes]
    envs = [
        _nav_env(config, s, random_obstacles, props, replan, test, route_params, prop_layout, route_source)
        for s in scenes
    ]
    if len(envs) == 1:
        return envs[0]
    return SceneFamily(envs, config.env.scene_share or None)


def _nav_env(
    config: TrainConfig,
    scene: str,
    random_obstacles,
    props,
    replan,
    test: bool,
    route_params,
    prop_layout,
    route_source,
) -> NavEnv:
    e = config.env
    return NavEnv(
        scene,
        difficulty="easy",
        frame_stack=e.frame_stack,
        animation_status=e.animation_status,
        random_obstacles=e.random_obstacles if random_obstacles is None else random_obstacles,
        alpha=e.alpha,
        ticks_per_decision=e.ticks_per_decision,
        max_decisions=e.max_decisions,
        max_range=e.max_range,
        easy_radius=config.curriculum.easy_radius,
        easy_on_structures=config.curriculum.easy_on_structures,
        hard_jump_share=0.0 if test else config.curriculum.hard_jump_share,
        hard_max_distance=e.hard_max_distance,
        hard_max_path=e.hard_max_path,
        time_limit_factor=e.time_limit_factor,
        path_distance=config.a3c.path_shaping > 0,
        route=e.route,
        route_props=e.route_props if props is None else props,
        route_replan=e.route_replan if replan is None else replan,
        route_params=route_params,
        start_anywhere=0.0 if test else e.start_anywhere,
        prop_layout=prop_layout or e.prop_layout,
        prop_codes=("obstacle",) if test else tuple(e.prop_codes),
        code_variation=0.0 if test else e.code_variation,
        route_source=(route_source or e.route_source) if e.route else "sdk",
    )


def model_spec(config: TrainConfig) -> ModelSpec:
    m = config.model
    return ModelSpec(
        frames=config.env.frame_stack,
        linear_size=linear_size(config.env.animation_status, config.env.route),
        core=m.core,
        hidden=m.hidden,
        lstm_layers=m.lstm_layers,
        lstm_size=m.lstm_size,
        encoder=m.encoder,
    )
