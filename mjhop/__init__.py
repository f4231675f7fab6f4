"""mjhop: MuJoCo simulation of a planar hopping leg with event-based speed control.

Importing the package registers the Gymnasium environment ``mjhop/Hopper-v0``
(:class:`mjhop.env.HopperEnv`; its native vector env, ``gymnasium.make_vec(...,
vectorization_mode="vector_entry_point")``, is :class:`mjhop.env.vector.HopperVectorEnv`);
``gymnasium.make("mjhop:mjhop/Hopper-v0")`` imports it first.
"""

from gymnasium.envs.registration import register, registry

if "mjhop/Hopper-v0" not in registry:
    register(
        id="mjhop/Hopper-v0",
        entry_point="mjhop.env:HopperEnv",
        vector_entry_point="mjhop.env.vector:HopperVectorEnv",
        max_episode_steps=1000,
    )
