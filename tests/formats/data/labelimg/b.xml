<annotation verified="yes">
	<folder>imgs</folder>
	<filename>b.png</filename>
	<path>/home/annotator/data/imgs/b.png</path>
	<source>
		<database>Unknown</database>
	</source>
	<size>
		<width>80</width>
		<height>64</height>
		<depth>1</depth>
	</size>
	<segmented>0</segmented>
	<object>
		<name>drône &amp; &lt;x&gt;</name>
		<pose>Unspecified</pose>
		<truncated>0</truncated>
		<difficult>1</difficult>
		<bndbox>
			<xmin>5</xmin>
			<ymin>6</ymin>
			<xmax>70</xmax>
			<ymax>60</ymax>
		</bndbox>
	</object>
</annotation>
