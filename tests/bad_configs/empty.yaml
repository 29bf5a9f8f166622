# expect-key: <top>
# expect-text: the file is empty
