"""Rig emulator: closed-loop truth plants with sensor models that write canonical logs.

Entry points: :func:`pipeline.emulate.catalogue.catalogue`, :func:`pipeline.emulate.catalogue.simulate`,
:func:`pipeline.emulate.datasets.build`.
"""
