"""Where datasets and recordings live: a local path, or a URL on object storage (``s3://``, ``gs://``).

- :mod:`~huron_data.storage.location`: a path or URL resolved once into a :class:`Location`
  (a ``pyarrow.fs`` filesystem and a path on it), with credentials and endpoints from the usual
  environment and ``storage_options`` as the escape hatch; local paths stay plain paths.
- :mod:`~huron_data.storage.objects`: the conditional operations object stores have and
  ``pyarrow.fs`` does not expose (create only if absent, replace or delete only if unchanged),
  the building blocks of a commit without rename.
- :mod:`~huron_data.storage.lease`: the writer lock of a dataset on object storage, a lease object
  taken with a conditional write, with its holder's identity and an expiry.
- :mod:`~huron_data.storage.access`: whole objects, sizes and listings, and what a failure to reach
  them means (:class:`StorageError`: no endpoint, refused credentials, no bucket), as one line.
- :mod:`~huron_data.storage.ranged`: byte ranges of objects, one ranged GET each
  (:class:`RemoteFile`), and the bounded local cache of them (:class:`RangeCache`).
"""

from __future__ import annotations

from huron_data._lazy import lazy_exports

_LAZY = {
    "Location": "huron_data.storage.location",
    "is_url": "huron_data.storage.location",
    "resolve": "huron_data.storage.location",
    "parse_storage_options": "huron_data.storage.location",
    "ObjectStore": "huron_data.storage.objects",
    "ObjectVersion": "huron_data.storage.objects",
    "PreconditionFailed": "huron_data.storage.objects",
    "object_store": "huron_data.storage.objects",
    "Lease": "huron_data.storage.lease",
    "LeaseLost": "huron_data.storage.lease",
    "LeaseRecord": "huron_data.storage.lease",
    "StorageError": "huron_data.storage.access",
    "RangeCache": "huron_data.storage.ranged",
    "RemoteFile": "huron_data.storage.ranged",
}

__all__ = sorted(_LAZY)

__getattr__, __dir__ = lazy_exports(__name__, _LAZY, globals())
