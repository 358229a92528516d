"""The token side of the VLM, free of model code: UniDriveVLA's driving prompt for Qwen3-VL, its tokenizers
(the checkpoint's tokenizer.json or the generated demo) and the M-RoPE ids Qwen3-VL gives a prompt's tokens.

Pure text and index code (no torch.nn): the data layer may build model inputs from it (a processor) as well
as the understanding expert. It imports nothing from vlga.
"""
