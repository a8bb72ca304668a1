"""Running the installed package as a user does: executables as processes, the DDS
scenario driver, the command flooder, the closed-loop demo, the excitation of a
calibration recording, and the host's readings
(CPU, stolen time, memory) the benchmarks report.

Used by ``make demo``, the benchmarks in bench/ and the tests. The top of the
dependency order: may import every sub-package.
"""
