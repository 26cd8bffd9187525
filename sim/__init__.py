"""The simulated world and what it takes to build and measure it: MuJoCo worlds (the truth), rendering,
the true calibration and drawn errors, world errors, the catalogue, truth meters, experiments, the remote
site's wiring, the local model's world, and the link (``sim.link``).

Truth stays here: it steps physics, renders and measures. Nothing here decides motion (that is
``servo``); nothing here imports ``app``. Controllers reach a world only through :class:`sim.site.SiteIO`.
"""
