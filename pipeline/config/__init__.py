"""The typed, validated view of params.yaml and the registry of the learners it may name: below
every layer that takes a params section, above the words and the grid it checks names against."""
