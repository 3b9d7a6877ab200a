"""CAU datasets: records and schemas, the on-disk store, validation, editing, and foreign formats.

Start with :mod:`dataset.timebase` (conventions), :mod:`dataset.records` (tables),
:mod:`dataset.store` (reading and safe writing) and :mod:`dataset.validate`.
"""
