"""Files and text: the bottom layer, which every other part of forcectrl (and the generator,
``modelgen``) may use.

- :mod:`~forcectrl.io.safeio`: bounded reads, atomic writes, file hashes;
- :mod:`~forcectrl.io.safeyaml`: YAML read with a bounded, alias-free composer;
- :mod:`~forcectrl.io.exprs`: numbers written as expressions (``pi/2``, ``-90 deg``);
- :mod:`~forcectrl.io.outputs`: output folders a command may write (never over its inputs);
- :mod:`~forcectrl.io.integrity`: the seal of a generated folder's manifest;
- :mod:`~forcectrl.io.textsafe`, :mod:`~forcectrl.io.progress`: terminal text and progress.

Imports: the standard library, numpy and PyYAML only; nothing else of forcectrl.
"""
