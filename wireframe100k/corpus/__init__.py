"""The source corpus, before ``cad`` in the data flow: ABC's archives fetched and unpacked into the
chunk layout the ``abc`` source reads (``fetch``), one row per model from ABC's stat files
(``survey``), a recipe's selection of models from that table (``select``), near-duplicate and
test-leakage checks (``dedupe``), and the shipped lists (``lists``: URLs, md5s, sizes, ABC-NEF ids).

Imports neither OCP nor bpy: the geometric duplicate check reads curves through ``cad`` only when
it runs.
"""
