<?xml version="1.0" encoding="latin-1"?>
<robot name="ré"><link name="base"/></robot>
