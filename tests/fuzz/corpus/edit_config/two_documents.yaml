---
steps: 1
...
---
steps: 2
