"""The loop as the report's block diagram (figure 3.1): blocks with declared ports
(`cosim.system.block`), one system table of blocks and connections (`cosim.system.table`), built from
a scenario and wired (`cosim.system.build`). The FMUs are blocks too (`cosim.system.fmu_blocks`)."""
