"""What the tests share and are not tests themselves: paths, fixtures, live servers, helpers."""
