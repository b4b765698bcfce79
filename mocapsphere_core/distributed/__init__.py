"""Libraries beyond one machine: a sharded index, and an engine that indexes and queries it on Ray.

- :mod:`.shards`: the sharded index on disk (shards, each an ordinary index folder of whole motions,
  plus a catalogue naming them with their checksums), building it incrementally with any executor,
  splitting a single-process index, and loading it in one process. No Ray here.
- :mod:`.merge`: the exact k-way merge of per-shard ranked result lists (no Ray either).
- :mod:`.ray_engine`: the only module that imports Ray (lazily, when ``--engine ray`` is asked for):
  indexing as Ray tasks, and one stateful actor per shard for queries.
"""

RAY_INSTALL_HINT = "the Ray engine needs Ray: pip install 'mocapsphere[ray]'"
