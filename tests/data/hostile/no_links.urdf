<?xml version="1.0"?>
<!-- no link at all -->
<robot name="hostile">
</robot>
