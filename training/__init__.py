"""Learning and tuning the gains, on top of ``tdcr_twin`` (never ``hardware``).

Scripts (``python training/NAME.py --help``):

    train_ddpg        DRL-MTJ: TorchRL DDPG on the gain-tuning environment, as a recipe
    tune_baselines    the paper law's fixed and fuzzy baselines (write_baselines: into the package)
    tune_compliance   the compliance law's per-plant baselines
    schedule_bound    what any gain schedule of the actor's form can reach (CMA-ES)
    sweep             Ray Tune sweeps of train_ddpg
    ship_policy       a run's best actor as a robot's shipped policy
    study_table       one line per run folder

The pieces of train_ddpg, importable: ``config`` (defaults, schema, checks), ``factories``
(environment, networks, exploration, loss, buffer), ``collectors`` (local, process and Ray
back ends), ``evaluation`` (the exported actor and its tracking), ``run_folder`` (logs,
checkpoint, plots), ``interrupts`` (Ctrl-C around critical sections), ``threads``.
"""
