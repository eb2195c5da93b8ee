"""Lossless MCAP logs of the felfw bus: writing, recovery reading, completeness, export.

- :mod:`felfw.logbook.schemas`  what a log holds (channel kinds, schemas, encodings)
- :mod:`felfw.logbook.sink`     the retrying byte sink (full disk, I/O errors)
- :mod:`felfw.logbook.writer`   MCAP files, chunk closing by time, rotation
- :mod:`felfw.logbook.recorder` bounded queue + writer thread (never blocks a producer)
- :mod:`felfw.logbook.bus_recorder` the standalone logger over Zenoh
- :mod:`felfw.logbook.table_recorder` the in-process logger's engine (plugin log.mcap)
- :mod:`felfw.logbook.reader`   reading complete and cut-short logs
- :mod:`felfw.logbook.info`     per-signal counts, rates, gaps and losses from sequence numbers
- :mod:`felfw.logbook.export`   a log as a CSV + dataset.json run
- :mod:`felfw.logbook.recover`  a cut-short log rewritten as a complete file
"""
