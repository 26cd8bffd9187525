"""The robot site: MuJoCo worlds (the truth), cameras, calibration (true and believed), kinematics.

Truth stays here. The true calibration and true object poses step physics, render images and feed the
error meters of reports; controllers reach a site only through :class:`sim.site.SiteIO`.
"""
