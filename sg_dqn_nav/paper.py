"""The paper's published numbers, as data (Zhou et al. 2021, Tables I and II; the seeds of its protocol).

No imports: the CLI prints these rows beside ours, the benchmarks compare run times with them.
"""

#: The network seeds of the paper's six training runs per method and scenario.
PAPER_SEEDS = (7, 17, 27, 37, 47, 57)

#: The paper's Table I (simple) and Table II (complex): scenario -> method -> metric (its columns, no timeout).
PAPER_ROWS = {
    "simple": {
        "orca": dict(success=0.824, collision=0.176, nav_time=12.07, disc_rate=0.053, avg_return=4.476,
                     run_time_ms=0.05),
        "dueling_dqn": dict(success=0.986, collision=0.013, nav_time=11.25, disc_rate=0.011, avg_return=6.120,
                            run_time_ms=2.67),
        "lm_sarl": dict(success=0.997, collision=0.003, nav_time=10.95, disc_rate=0.013, avg_return=6.297,
                        run_time_ms=42.50),
        "mp_rgl": dict(success=0.997, collision=0.003, nav_time=10.57, disc_rate=0.017, avg_return=6.388,
                       run_time_ms=23.07),
        "sg_dqn": dict(success=0.996, collision=0.004, nav_time=10.15, disc_rate=0.025, avg_return=6.507,
                       run_time_ms=10.18),
    },
    "complex": {
        "orca": dict(success=0.769, collision=0.222, nav_time=13.88, disc_rate=0.095, avg_return=3.689,
                     run_time_ms=0.08),
        "dueling_dqn": dict(success=0.950, collision=0.048, nav_time=13.66, disc_rate=0.029, avg_return=5.283,
                            run_time_ms=2.76),
        "lm_sarl": dict(success=0.993, collision=0.007, nav_time=12.47, disc_rate=0.015, avg_return=5.860,
                        run_time_ms=53.10),
        "mp_rgl": dict(success=0.994, collision=0.006, nav_time=11.88, disc_rate=0.028, avg_return=6.033,
                       run_time_ms=29.04),
        "sg_dqn": dict(success=0.992, collision=0.008, nav_time=11.71, disc_rate=0.032, avg_return=6.035,
                       run_time_ms=14.12),
    },
}

#: The authors' follow-up (SG-D3QN, nubot-nudt/SG-D3QN ``crowd_nav/tsrl5humannoh.out``, test of 2021-11-09): its
#: unicycle robot (rotation within +-pi, 81 actions), simple scenario, 1000 test cases, planning depth 1; its log
#: gives success, collision and navigation time only (its reward and return are on another scale).
SG_D3QN_UNICYCLE_LOG = {"simple": {"sg_dqn": dict(success=0.999, collision=0.001, nav_time=9.933)}}
