"""Suite-wide test ordering.

Under the README's `-n auto --dist loadfile` a test file is one unit of work for a worker. Files marked
`heavy` (minutes of FEM each) are collected first, so that the light files fill the other worker's time
instead of one heavy file running alone at the end of the run.
"""


def pytest_collection_modifyitems(items):
    items.sort(key=lambda item: item.get_closest_marker("heavy") is None)  # stable: file order kept
