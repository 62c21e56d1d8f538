"""The run around the block diagram: its inputs (manipulators), its outputs (the log file, the summary),
its stops (signals, interrupts between ticks), the live view and the warm-up of the compiled cores."""
