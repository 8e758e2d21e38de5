"""The generation stage: `depthnav generate` (stage), its resumable work directory (partial),
`depthnav inspect` (inspect) and `depthnav bench generate` (bench); torch is never imported."""
