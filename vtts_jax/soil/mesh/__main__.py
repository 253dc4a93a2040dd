"""``python -m vtts_jax.soil.mesh CONFIG --out FILE``: mesh a config (as ``vtts mesh``)."""

from vtts_jax.soil.mesh.build import main

raise SystemExit(main())
