"""The language side without a network: the region phrases of each language and the instruction
parser (lexicon), the paper's evaluation suites written in them (suites), and the fonts that draw them."""
