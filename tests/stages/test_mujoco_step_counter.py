"""A MuJoCo environment's step goes through the reference's step counter (_update_counter)."""

import pytest


@pytest.mark.mujoco
def test_mujoco_step_goes_through_the_reference_counter():
    from stages.environments.mujoco import BaseHopper

    class Counted(BaseHopper):
        calls = 0

        def _update_counter(self, out_step):
            Counted.calls += 1
            return super()._update_counter(out_step)

    env = Counted(obj_name="h", horizon=2)
    env.reset()
    infos = [env.step(env.sample_from_box_action_space())[3] for _ in range(2)]
    assert Counted.calls == 2 and infos[-1].get("horizon_reached") and env.n_steps == 2
