"""The scripting API: everything a co-simulation script needs, in one import.

    from cosim.api import load_scenario, override, Simulation

    sc = override(load_scenario("sprint"), ["traction.enabled=false"])
    summary = Simulation(sc, "logs/sprint-no-tc.mcap").run()
    print(summary.table(), summary.log_path)

Build a scenario in code with `scenario_from_dict({...})` (same fields as the TOML files, see
cosim/config/scenario.py). Step the loop yourself with a callback per tick: `Simulation(...).run(on_tick=f)`
calls f(TickState) every tick (time, plant outputs, estimate, planner output, reference, voltages);
or call `start()`, then `step()` as often as you like (changing `sim.inputs` between ticks), then
`finish()` for the summary.
"""

from cosim.master import Simulation, Summary, TickState, run_scenario
from cosim.config.scenario import Scenario, apply_overrides as override, builtin_names, from_dict as scenario_from_dict
from cosim.config.scenario import load as load_scenario

__all__ = ["Scenario", "Simulation", "Summary", "TickState", "builtin_names", "load_scenario", "override",
           "run_scenario", "scenario_from_dict"]
